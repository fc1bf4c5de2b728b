"""Sphinx configuration of the gsp-drake documentation site.

Build (from the repository's root, in a venv with ``pip install -e ".[docs]"``)::

    python -m sphinx -W -b html docs docs/_build/html

``-D plot_gallery=0`` skips running the gallery's examples (a quick build of the pages). The
build needs no network: intersphinx uses only inventories found on this machine (see
``INVENTORIES``), and no page loads anything from outside.
"""

from __future__ import annotations

import importlib
import inspect
import os
import pkgutil
import shutil
import sys
from pathlib import Path

DOCS = Path(__file__).resolve().parent
ROOT = DOCS.parent
sys.path.insert(0, str(DOCS / "_ext"))
sys.path.insert(0, str(ROOT))  # the checkout's gsp_drake, also without an install
os.environ.setdefault("MPLBACKEND", "Agg")

import gsp_drake  # noqa: E402

project = "gsp-drake"
author = "the gsp-drake authors"
copyright = "the gsp-drake authors"
release = version = gsp_drake.__version__

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.napoleon",
    "sphinx.ext.intersphinx",
    "sphinx_gallery.gen_gallery",
    "pydrake_system",
]

source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
root_doc = "index"
# sg_execution_times.rst: sphinx-gallery's "Computation times" pages, not written (they load
# jQuery and DataTables from a CDN); an older build's copies are not read either.
exclude_patterns = ["_build", ".gitignore", "auto_examples/*.ipynb",
                    "auto_examples/*.py", "auto_examples/*.zip", "auto_examples/*.json",
                    "sg_execution_times.rst", "auto_examples/sg_execution_times.rst"]

# ------------------------------------------------------------------------ HTML: the theme
html_theme = "pydata_sphinx_theme"
html_title = f"gsp-drake {release}"
html_static_path = ["_static"]
# gsp_drake.css: code blocks wrap their long lines (no block hides its right part).
html_css_files = ["gsp_drake.css"]
html_theme_options = {
    "navigation_depth": 2,
    "show_toc_level": 2,
    "navbar_align": "left",
    "secondary_sidebar_items": ["page-toc"],
    "footer_start": ["copyright"],
    "footer_end": ["sphinx-version"],
}
html_show_sourcelink = False
html_context = {"default_mode": "auto"}  # the theme logs an error on a first visit without it
# The pages without sub-pages have no left sidebar (it would be an empty "Section Navigation").
html_sidebars = {page: [] for page in ("index", "getting-started", "concepts", "audit",
                                       "bad-input", "speed", "where-to-change")}
highlight_language = "none"  # a fence without a language is a command line, not Python
html_last_updated_fmt = None

# ------------------------------------------------------------------------ Markdown pages
myst_enable_extensions = ["colon_fence", "deflist"]
myst_heading_anchors = 3

# ------------------------------------------------------------------------ the API reference
add_module_names = False
toc_object_entries_show_parents = "hide"
autodoc_default_options = {"members": True, "show-inheritance": True,
                           "member-order": "bysource"}
autodoc_typehints = "description"
autodoc_typehints_description_target = "documented_params"
autodoc_typehints_format = "short"
autodoc_class_signature = "mixed"
autoclass_content = "class"
autodoc_preserve_defaults = True
autosummary_generate = False
napoleon_google_docstring = True
napoleon_numpy_docstring = False
napoleon_use_ivar = True
napoleon_use_rtype = False
napoleon_attr_annotations = True

# What the API check of docs/_ext/pydrake_system.py holds to its standard (a docstring with a
# summary, Args/Returns, type hints): every name exported by gsp_drake/__init__.py and the
# subpackages' __init__ (their __all__). The feature packages (station, stack, hardware,
# calibration, cueing, sweeps, scoring, paper) are in the reference module by module (every
# documented name), not under this check.
PUBLIC_PACKAGES = ("gsp_drake", "gsp_drake.kinematics", "gsp_drake.model", "gsp_drake.control",
                   "gsp_drake.simulation")
gsp_public_api = {name: list(importlib.import_module(name).__all__) for name in PUBLIC_PACKAGES}
# Not checked, with the reason: gsp_drake/simulation/scenarios.py is being edited in another
# change (its docstrings get their Args/Returns there).
gsp_public_api_exempt = ()

# ------------------------------------------------------------------------ intersphinx, offline
# Inventories found on this machine only (Debian's python-*-doc packages, or a folder named by
# GSP_DRAKE_INVENTORIES holding NAME.inv files): the build never reaches the network and never
# fails for a missing one (the links to that project are then plain text).
INVENTORIES = {
    "python": ("https://docs.python.org/3/", [
        "/usr/share/doc/python3-doc/html/objects.inv",
        "/usr/share/doc/python3.11/html/objects.inv",
        "/usr/share/doc/python3.12/html/objects.inv",
        "/usr/share/doc/python3.13/html/objects.inv"]),
    "numpy": ("https://numpy.org/doc/stable/", [
        "/usr/share/doc/python-numpy/html/objects.inv",
        "/usr/share/doc/python-numpy-doc/html/objects.inv"]),
    "scipy": ("https://docs.scipy.org/doc/scipy/", [
        "/usr/share/doc/python-scipy-doc/html/objects.inv"]),
    "sklearn": ("https://scikit-learn.org/stable/", [
        "/usr/share/doc/python-sklearn-doc/html/objects.inv"]),
    "dask": ("https://docs.dask.org/en/stable/", [
        "/usr/share/doc/python-dask-doc/html/objects.inv"]),
    "pydrake": ("https://drake.mit.edu/pydrake/", []),  # no offline inventory is packaged
}


def _local_inventories():
    extra = os.environ.get("GSP_DRAKE_INVENTORIES")
    mapping = {}
    for name, (url, candidates) in INVENTORIES.items():
        found = [Path(extra) / f"{name}.inv"] if extra else []
        found += [Path(c) for c in candidates]
        for path in found:
            if path.is_file():
                mapping[name] = (url, str(path))
                break
    return mapping


intersphinx_mapping = _local_inventories()
intersphinx_timeout = 2

# ------------------------------------------------------------------------ the gallery
# The examples write their files (sweep folders, replays, calibration files) here, outside the
# sources; the replays are copied into the site's _static/replays/ when the build ends.
GALLERY_OUTPUT = DOCS / "_build" / "gallery_output"
os.environ["GSP_DRAKE_EXAMPLES_OUT"] = str(GALLERY_OUTPUT)

sphinx_gallery_conf = {
    "examples_dirs": str(ROOT / "examples"),
    "gallery_dirs": "auto_examples",
    "filename_pattern": r"/plot_",
    "within_subsection_order": "gallery_order.ExampleOrder",
    "run_stale_examples": True,  # every build runs every example: the gallery is its test
    "remove_config_comments": True,
    "download_all_examples": False,
    "show_memory": False,
    "min_reported_time": 1,
    "capture_repr": (),
    "matplotlib_animations": False,
    "reset_modules": ("matplotlib",),
    "show_signature": False,
    "write_computation_times": False,  # its pages load scripts from a CDN: nothing from outside
}


# ------------------------------------------------------------------------ generated API pages
API = DOCS / "api"
LAYERS = (
    ("Bottom layer: geometry and helpers", ("gsp_drake.geometry", "gsp_drake.jacobian",
                                            "gsp_drake.resources", "gsp_drake.files",
                                            "gsp_drake.errors", "gsp_drake.checks",
                                            "gsp_drake.plotting", "gsp_drake.small_matrices",
                                            "gsp_drake.lazy",
                                            "gsp_drake.lcmtypes")),
    ("Kinematics", ("gsp_drake.kinematics",)),
    ("Model", ("gsp_drake.model",)),
    ("Control", ("gsp_drake.control",)),
    ("The station", ("gsp_drake.station",)),
    ("The controller stack", ("gsp_drake.stack",)),
    ("Simulation: the scenario and the closed loop", ("gsp_drake.simulation",)),
    ("A run's metrics", ("gsp_drake.metrics",)),
    ("Sim-to-real over LCM", ("gsp_drake.hardware",)),
    ("Calibration", ("gsp_drake.calibration",)),
    ("Motion cueing", ("gsp_drake.cueing",)),
    ("Sweeps", ("gsp_drake.sweeps",)),
    ("Scoring and tuning", ("gsp_drake.scoring",)),
    ("The paper's study", ("gsp_drake.paper",)),
    ("The command line", ("gsp_drake.cli",)),
)


def _submodules(package: str) -> list[str]:
    module = importlib.import_module(package)
    if not hasattr(module, "__path__"):
        return []
    return sorted(info.name for info in pkgutil.iter_modules(module.__path__, package + ".")
                  if not info.name.rsplit(".", 1)[-1].startswith("_"))


def _title(text: str, mark: str = "=") -> str:
    return f"{text}\n{mark * len(text)}\n"


def _data_home(package: str, name: str) -> str | None:
    """The module below ``package`` that defines the constant ``name`` with a docstring."""
    from sphinx.pycode import ModuleAnalyzer

    stack = [package]
    while stack:
        current = stack.pop()
        try:
            docs = ModuleAnalyzer.for_module(current).find_attr_docs()
        except Exception:  # noqa: BLE001 - a module without source: nothing documented
            docs = {}
        if ("", name) in docs:
            return current
        stack.extend(_submodules(current))
    return None


def _canonical(package: str, name: str) -> str:
    """Where ``package.name`` is documented: where it is defined."""
    obj = getattr(importlib.import_module(package), name)
    if inspect.isclass(obj) or inspect.isfunction(obj):
        return f"{obj.__module__}.{obj.__qualname__}"
    home = _data_home(package, name)
    return f"{home or package}.{name}"


def _relative(current: str, target: str) -> str:
    """``target`` as autosummary wants it on the page of module ``current``."""
    prefix = current + "."
    return target[len(prefix):] if target.startswith(prefix) else target


def _module_page(name: str) -> str:
    module = importlib.import_module(name)
    exported = getattr(module, "__all__", None)
    is_package = hasattr(module, "__path__")
    lines = [_title(name), f".. automodule:: {name}"]
    if is_package and exported is not None:
        # The package re-exports names its modules define: a table of them here, each
        # documented once, where it is defined.
        lines += ["   :no-members:", "", _title("Public names", "-"),
                  ".. autosummary::", "   :nosignatures:", ""]
        lines += [f"   ~{_relative(name, _canonical(name, n))}"
                  for n in sorted(exported, key=str.lower)]
    elif is_package:
        lines += ["   :no-members:"]
    children = _submodules(name)
    if children:
        lines += ["", _title("Modules", "-"), ".. toctree::", "   :maxdepth: 1", ""]
        lines += [f"   {child}" for child in children]
    return "\n".join(lines) + "\n"


def write_api_pages() -> None:
    """docs/api/: a page per module (automodule) and the index, generated from the package
    (so a module added to gsp_drake is in the reference without editing the docs)."""
    if API.exists():
        shutil.rmtree(API)
    API.mkdir()
    index = [_title("API reference"),
             "Generated from the docstrings (``sphinx.ext.autodoc``, Google style through "
             "``napoleon``). The public API is what ``gsp_drake`` and its subpackages export "
             "(their ``__all__``); every module is listed, in the layers' order (each imports "
             "only from its own layer and those below).", ""]
    index += [".. autosummary::", "   :nosignatures:", ""]
    index += [f"   ~{_canonical('gsp_drake', n)}" for n in sorted(gsp_drake.__all__,
                                                                 key=str.lower)]
    index.append("")
    pages = []
    for layer, roots in LAYERS:
        index += [_title(layer, "-"), ".. toctree::", "   :maxdepth: 1", ""]
        for root in roots:
            index.append(f"   {root}")
            stack = [root]
            while stack:
                current = stack.pop()
                pages.append(current)
                stack.extend(_submodules(current))
        index.append("")
    for page in pages:
        (API / f"{page}.rst").write_text(_module_page(page))
    (API / "index.rst").write_text("\n".join(index) + "\n")


write_api_pages()


def _reset_gallery_output(app) -> None:
    if GALLERY_OUTPUT.exists():
        shutil.rmtree(GALLERY_OUTPUT)
    GALLERY_OUTPUT.mkdir(parents=True)


def _copy_replays(app, exception) -> None:
    """The examples' Meshcat replays into the site (their pages embed them)."""
    if exception is not None or app.builder.format != "html":
        return
    target = Path(app.outdir) / "_static" / "replays"
    target.mkdir(parents=True, exist_ok=True)
    for replay in sorted(GALLERY_OUTPUT.glob("**/*.html")):
        shutil.copy2(replay, target / replay.name)


def setup(app):
    # Before sphinx-gallery runs the examples (its own handler is connected at priority 500).
    app.connect("builder-inited", _reset_gallery_output, priority=100)
    app.connect("build-finished", _copy_replays)
