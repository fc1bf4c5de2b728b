"""Where the package's data files are, installed or not: ``importlib.resources`` on the
``gsp_drake.data`` package (the top-level ``models/`` folder of the source tree, mapped into
the package by pyproject.toml) and on the shipped scenarios."""

from importlib.metadata import PackageNotFoundError, version
from importlib.resources import as_file, files
from pathlib import Path

MODELS_PACKAGE = "gsp_drake.data"
SCENARIOS_PACKAGE = "gsp_drake.simulation"


def package_version() -> str:
    """The installed package's version (``pyproject.toml``, the one place it is written);
    "0+unknown" for a source tree on ``sys.path`` without an install."""
    try:
        return version("gsp-drake")
    except PackageNotFoundError:
        return "0+unknown"


def model_file(name: str) -> Path:
    """A file of ``models/`` (e.g. "gsp_table1.yaml", "initializers/default_svr.npz") as a
    filesystem path. Wheels install as plain files, so the path stays valid after the call."""
    with as_file(files(MODELS_PACKAGE).joinpath(name)) as path:
        return Path(path)


def scenario_dir() -> Path:
    """The folder of the shipped scenario YAML files."""
    with as_file(files(SCENARIOS_PACKAGE).joinpath("scenarios")) as path:
        return Path(path)


def sweep_spec_dir() -> Path:
    """The folder of the shipped sweep specs (the README's studies)."""
    with as_file(files("gsp_drake.sweeps").joinpath("specs")) as path:
        return Path(path)
