"""Public names imported when first used (PEP 562): a package's ``__init__`` lists each name
with the module that defines it, so that importing the package loads no Drake, Dask or
Optuna until a name is used (``gsp-drake --help`` imports the packages, not their work)."""

import importlib
import sys
from collections.abc import Callable, Mapping
from typing import Any


def lazy_exports(package: str, exports: Mapping[str, str]
                 ) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """The ``__getattr__`` and ``__dir__`` of the package named ``package`` (its
    ``__name__``, while its ``__init__`` runs) for ``exports`` (public name -> module).

    Returns:
        ``(__getattr__, __dir__)``: the first imports a name's module on first use and keeps
        the name in the package (later uses are plain attribute reads); the second lists
        the package's names with the public ones.
    """
    namespace = vars(sys.modules[package])

    def get_attribute(name: str) -> Any:
        if name in exports:
            value = getattr(importlib.import_module(exports[name]), name)
            namespace[name] = value
            return value
        raise AttributeError(f"module {package!r} has no attribute {name!r}")

    def names() -> list[str]:
        return sorted({*namespace, *exports})

    return get_attribute, names
