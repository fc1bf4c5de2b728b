"""The paper's study: Cases 1-3 and their metrics, tables and figures, the FK study (Case 4),
the design figures, and ``reproduce`` (all of them into one folder).

``reproduce``, ``fk_benchmark`` and their types are imported when first used (PEP 562), so
that importing the package loads no Drake.
"""

import importlib

# Each public name and the module that defines it.
_EXPORTS = {
    "reproduce": "gsp_drake.paper.reproduction",
    "fk_benchmark": "gsp_drake.paper.reproduction",
    "Reproduction": "gsp_drake.paper.reproduction",
    "ReproduceInterrupted": "gsp_drake.paper.reproduction",
}
__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> object:
    """The public name ``name``, imported from its module on first use."""
    if name in _EXPORTS:
        value = getattr(importlib.import_module(_EXPORTS[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'gsp_drake.paper' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted([*globals(), *__all__])
