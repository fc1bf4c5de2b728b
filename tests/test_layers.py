"""The package's layers: each module imports gsp_drake only from its own layer or the layers
below it (imports inside functions included), and nothing imports in a circle."""

import ast
import graphlib
import re
from pathlib import Path

import gsp_drake

PACKAGE = Path(gsp_drake.__file__).resolve().parent
# Bottom to top, a level a tuple: a module imports from its own package or from a level below
# (two packages of one level, ``station`` and ``stack``, never import each other).
# docs/concepts.md ("The layers") states the same rule.
LEVELS = [("lcmtypes", "errors", "files", "resources", "small_matrices", "jacobian", "plotting",
           "checks", "lazy"),
          ("geometry",), ("kinematics",), ("model",), ("control",), ("station", "stack"),
          ("simulation",), ("metrics",), ("hardware",), ("calibration",), ("cueing",),
          ("sweeps",), ("scoring",), ("paper",), ("cli",)]
LAYERS = [name for level in LEVELS for name in level]
_LEVEL = {name: index for index, level in enumerate(LEVELS) for name in level}
# The bottom level's modules are independent helpers: they may import one another.
_BOTTOM = set(LEVELS[0])


def _module_name(path):
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imports(path):
    """Every gsp_drake module ``path`` imports, anywhere in the file."""
    tree = ast.parse(path.read_text(), filename=str(path))
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names if a.name.startswith("gsp_drake"))
        elif isinstance(node, ast.ImportFrom) and node.module and \
                node.module.startswith("gsp_drake"):
            # "from gsp_drake.paper import cases" imports the module gsp_drake.paper.cases;
            # "from gsp_drake.paper import reproduce" a name of the package gsp_drake.paper.
            for alias in node.names:
                target = f"{node.module}.{alias.name}"
                is_module = (PACKAGE.parent / target.replace(".", "/")).with_suffix(".py")
                found.add(target if is_module.exists() else node.module)
    return found


def _layer(module):
    parts = module.split(".")
    if len(parts) == 1:
        return None  # the package's own __init__: the public names, above every layer
    return parts[1]


def _allowed(source, target):
    """Whether layer ``source`` may import layer ``target``."""
    if source == target or (source in _BOTTOM and target in _BOTTOM):
        return True
    return _LEVEL[target] < _LEVEL[source]


def _graph():
    modules = {_module_name(p): p for p in PACKAGE.rglob("*.py")}
    return {name: {i for i in _imports(path) if i in modules} for name, path in modules.items()}


def test_every_module_belongs_to_a_layer():
    for module in _graph():
        parts = module.split(".")
        assert len(parts) == 1 or parts[1] in LAYERS + ["data"], module


def test_imports_go_down_the_layers_only():
    wrong = []
    for module, imported in _graph().items():
        if _layer(module) is None:
            continue
        for target in imported:
            if target == "gsp_drake":
                wrong.append(f"{module} imports the package top level")
            elif not _allowed(_layer(module), _layer(target)):
                wrong.append(f"{module} ({_layer(module)}) imports {target} "
                             f"({_layer(target)})")
    assert not wrong, "\n".join(wrong)


def test_no_import_cycle():
    graph = _graph()
    # A package's __init__ re-exports its modules; an edge module -> its own package is the
    # package being imported first, not a cycle of the code.
    edges = {m: {t for t in imported if not m.startswith(t + ".")}
             for m, imported in graph.items()}
    graphlib.TopologicalSorter(edges).prepare()  # raises CycleError naming the circle


def test_the_rule_catches_an_upward_import(tmp_path):
    bad = tmp_path / "bad.py"
    bad.write_text("def f():\n    from gsp_drake.paper.cases import run_case\n")
    assert "gsp_drake.paper.cases" in _imports(bad)


def test_the_concepts_page_draws_every_package():
    """docs/concepts.md's layer diagram names each package and top module of the package, and
    no folder that is not one (the page and this test state one rule)."""
    page = (PACKAGE.parent / "docs" / "concepts.md").read_text()
    diagram = page.split("## The layers", 1)[1].split("```", 2)[1]
    for name in LAYERS:
        path = "gsp_drake/" + name + ("/" if (PACKAGE / name).is_dir() else ".py")
        assert path in diagram or re.search(rf"\b{name}\b", diagram), f"{name} is not on the page"
    for folder in re.findall(r"gsp_drake/(\w+)/", diagram):
        assert folder in LAYERS, f"the page draws gsp_drake/{folder}/, which is no layer"
