"""Parameter sweeps: the sweep spec (a YAML grid over a scenario), the runs through Dask, and
the results file they write.

``sweep_study`` is the entry a notebook calls, as ``gsp-drake sweep`` does (the spec, the
cluster's options and the folder checked before any run); it, ``load_sweep`` and their types
are imported when first used (PEP 562), so that importing the package loads no Drake or Dask.
"""

import importlib
from typing import TYPE_CHECKING, Any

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


def __getattr__(name: str) -> Any:
    """The public name ``name``, imported from its module on first use."""
    if name in _EXPORTS:
        value = getattr(importlib.import_module(_EXPORTS[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'gsp_drake.sweeps' has no attribute {name!r}")


def __dir__() -> list[str]:
    """The module's names with the lazily imported public ones."""
    return sorted([*globals(), *__all__])
