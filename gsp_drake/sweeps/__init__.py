"""Parameter sweeps: the sweep spec (a YAML grid over a scenario), the runs through Dask, and
the results file they write.

``sweep_study`` is the entry a notebook calls, as ``gsp-drake sweep`` does (the spec, the
cluster's options and the folder checked before any run); it, ``load_sweep`` and their types
are imported when first used (PEP 562), so that importing the package loads no Drake or Dask.
"""

from typing import TYPE_CHECKING

from gsp_drake.lazy import lazy_exports

if TYPE_CHECKING:  # the type checker sees the names; at run time __getattr__ imports them
    from gsp_drake.sweeps.spec import Sweep as Sweep
    from gsp_drake.sweeps.spec import load_sweep as load_sweep
    from gsp_drake.sweeps.sweep import SweepResult as SweepResult
    from gsp_drake.sweeps.sweep import sweep_study as sweep_study

# Each public name and the module that defines it.
_EXPORTS = {
    "sweep_study": "gsp_drake.sweeps.sweep",
    "SweepResult": "gsp_drake.sweeps.sweep",
    "load_sweep": "gsp_drake.sweeps.spec",
    "Sweep": "gsp_drake.sweeps.spec",
}
__all__ = sorted(_EXPORTS)


__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
