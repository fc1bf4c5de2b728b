"""Scoring controllers: the battery of runs, the scorecard, and tuning (objective, study,
outputs).

The entries a notebook calls, as ``gsp-drake score`` and ``gsp-drake tune`` do: ``score`` (the
battery and the scorecard of some controllers) and ``tune`` (a controller's parameters
searched on the battery). They and their result types are imported when first used (PEP
562), so that importing the package loads no Drake, Dask or Optuna.
"""

from typing import TYPE_CHECKING

from gsp_drake.lazy import lazy_exports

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


__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
