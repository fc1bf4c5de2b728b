"""No function or method of the package is longer than 80 lines (issue 27): a long one is split
into named steps in its module. Only numba-compiled kernels are exempt (a kernel's loop is one
compiled unit), recognised by their ``njit``/``jit`` decorator imported from numba, not by name.

A function's length is ``end_lineno - lineno + 1``: from its ``def`` line to its last line,
docstring included, decorators excluded."""

import ast
import textwrap
from pathlib import Path

import gsp_drake

PACKAGE = Path(gsp_drake.__file__).resolve().parent
MAX_LINES = 80
NUMBA_DECORATORS = ("njit", "jit")

Function = ast.FunctionDef | ast.AsyncFunctionDef


def _numba_names(tree: ast.Module) -> tuple[set[str], set[str]]:
    """The names the module binds to numba's ``njit``/``jit`` (``from numba import njit as
    nj``) and to numba itself (``import numba as nb``)."""
    decorators: set[str] = set()
    modules: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module == "numba" and node.level == 0:
            decorators.update(a.asname or a.name for a in node.names
                              if a.name in NUMBA_DECORATORS)
        elif isinstance(node, ast.Import):
            modules.update(a.asname or a.name.split(".")[0] for a in node.names
                           if a.name == "numba" or a.name.startswith("numba."))
    return decorators, modules


def _compiled(function: Function, decorators: set[str], modules: set[str]) -> bool:
    """Whether ``function`` is decorated with numba's njit or jit (called or not:
    ``@njit``, ``@njit(cache=True)``, ``@numba.jit(nopython=True)``)."""
    for decorator in function.decorator_list:
        target = decorator.func if isinstance(decorator, ast.Call) else decorator
        if isinstance(target, ast.Name) and target.id in decorators:
            return True
        if isinstance(target, ast.Attribute) and target.attr in NUMBA_DECORATORS and \
                isinstance(target.value, ast.Name) and target.value.id in modules:
            return True
    return False


def long_functions(path: Path, *, root: Path) -> list[str]:
    """Every function or method of ``path`` (nested ones included) longer than MAX_LINES and
    not numba-compiled, as ``file:line qualified.name (N lines)``."""
    tree = ast.parse(path.read_text(), filename=str(path))
    decorators, modules = _numba_names(tree)
    found: list[str] = []

    def visit(node: ast.AST, prefix: str) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)):
                name = f"{prefix}{child.name}"
                assert child.end_lineno is not None
                lines = child.end_lineno - child.lineno + 1
                if lines > MAX_LINES and not _compiled(child, decorators, modules):
                    found.append(f"{path.relative_to(root)}:{child.lineno} {name} "
                                 f"({lines} lines)")
                visit(child, f"{name}.<locals>.")
            elif isinstance(child, ast.ClassDef):
                visit(child, f"{prefix}{child.name}.")
            else:
                visit(child, prefix)

    visit(tree, "")
    return found


def _package_files() -> list[Path]:
    return sorted(PACKAGE.rglob("*.py"))


def test_no_function_of_the_package_is_over_80_lines():
    files = _package_files()
    assert len(files) > 50, f"the walk found only {len(files)} modules under {PACKAGE}"
    found = [entry for path in files for entry in long_functions(path, root=PACKAGE.parent)]
    assert not found, (f"{len(found)} functions over {MAX_LINES} lines (split them into "
                       "named steps):\n" + "\n".join(found))


def _function(name: str, lines: int, decorators: tuple[str, ...] = ()) -> str:
    """Source of a function ``lines`` long (def line to last line) under ``decorators``."""
    body = "".join(f"    x{k} = {k}\n" for k in range(lines - 2))
    return "".join(f"{d}\n" for d in decorators) + f"def {name}():\n{body}    return 0\n"


def test_the_rule_catches_81_lines_and_exempts_only_numba_kernels(tmp_path):
    source = "\n\n".join([
        "import numba\nimport numba as nb\nfrom numba import jit, njit as compile_it\n",
        _function("just_80", 80, ("@functools.cache",)),  # decorators do not count
        _function("too_long", 81),
        _function("kernel", 120, ("@compile_it(cache=True)",)),
        _function("bare_kernel", 120, ("@jit",)),
        _function("module_kernel", 120, ("@numba.njit",)),
        _function("alias_kernel", 120, ("@nb.jit(nopython=True)",)),
        _function("other_decorator", 81, ("@functools.cache",)),
        "class Holder:\n" + textwrap.indent(_function("long_method", 90), "    "),
        "def outer():\n" + textwrap.indent(_function("inner", 82), "    ") + "    return inner\n",
    ])
    path = tmp_path / "module.py"
    path.write_text(source)
    found = long_functions(path, root=tmp_path)
    names = [entry.split()[1] for entry in found]
    assert names == ["too_long", "other_decorator", "Holder.long_method", "outer",
                     "outer.<locals>.inner"], found
    assert any(entry.startswith("module.py:") and entry.endswith("too_long (81 lines)")
               for entry in found), found


def test_a_decorator_named_njit_but_not_numbas_is_no_exemption(tmp_path):
    source = "\n\n".join([
        "def njit(function):\n    return function\n",  # the module's own, not numba's
        _function("not_a_kernel", 81, ("@njit",)),
        "from mylib import jit\n",
        _function("nor_this", 81, ("@jit",)),
    ])
    path = tmp_path / "fake.py"
    path.write_text(source)
    names = [entry.split()[1] for entry in long_functions(path, root=tmp_path)]
    assert names == ["not_a_kernel", "nor_this"]
