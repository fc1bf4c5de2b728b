"""The paper's study: Cases 1-3 and their metrics, tables and figures, the FK study (Case 4),
the design figures, and ``reproduce`` (all of them into one folder).

``reproduce``, ``fk_benchmark`` and their types are imported when first used (PEP 562), so
that importing the package loads no Drake.
"""

from gsp_drake.lazy import lazy_exports

# Each public name and the module that defines it.
_EXPORTS = {
    "reproduce": "gsp_drake.paper.reproduction",
    "fk_benchmark": "gsp_drake.paper.reproduction",
    "Reproduction": "gsp_drake.paper.reproduction",
    "ReproduceInterrupted": "gsp_drake.paper.reproduction",
}
__all__ = sorted(_EXPORTS)


__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
