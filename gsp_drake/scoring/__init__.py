"""Scoring controllers: the battery of runs, the scorecard, and tuning (objective, study,
outputs).

The entries a notebook calls, as ``gsp-drake score`` and ``gsp-drake tune`` do: ``score`` (the
battery and the scorecard of some controllers) and ``tune`` (a controller's parameters
searched on the battery). They and their result types are imported when first used (PEP
562), so that importing the package loads no Drake, Dask or Optuna.
"""

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # the type checker sees the names; at run time __getattr__ imports them
    from gsp_drake.scoring.outputs import TuneResult as TuneResult
    from gsp_drake.scoring.scorecard import ScoreResult as ScoreResult
    from gsp_drake.scoring.scorecard import score as score
    from gsp_drake.scoring.tuning import tune as tune

# Each public name and the module that defines it.
_EXPORTS = {
    "score": "gsp_drake.scoring.scorecard",
    "ScoreResult": "gsp_drake.scoring.scorecard",
    "tune": "gsp_drake.scoring.tuning",
    "TuneResult": "gsp_drake.scoring.outputs",
}
__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    """The public name ``name``, imported from its module on first use."""
    if name in _EXPORTS:
        value = getattr(importlib.import_module(_EXPORTS[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'gsp_drake.scoring' has no attribute {name!r}")


def __dir__() -> list[str]:
    """The module's names with the lazily imported public ones."""
    return sorted([*globals(), *__all__])
