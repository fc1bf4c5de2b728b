"""Motion cueing: the classical washout, vehicle motion files, the vestibular model, the
workspace fit of a cueing filter, and the cue run with its report.

``cue`` (``gsp-drake cue``) and the cue run's types are imported when first used (PEP 562), so
that importing the package loads no Drake.
"""

import importlib

# Each public name and the module that defines it.
_EXPORTS = {
    "DEFAULT_CONTROLLER": "gsp_drake.cueing.names",
    "MANOEUVRES": "gsp_drake.cueing.names",
    "cue": "gsp_drake.cueing.report",
    "CuePlan": "gsp_drake.cueing.report",
    "CueResult": "gsp_drake.cueing.report",
    "plan_cue": "gsp_drake.cueing.report",
    "run_cue": "gsp_drake.cueing.report",
    "write_cue": "gsp_drake.cueing.report",
    "CueingParameters": "gsp_drake.cueing.washout",
    "VehicleMotion": "gsp_drake.cueing.motion_csv",
}
__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> object:
    """The public name ``name``, imported from its module on first use."""
    if name in _EXPORTS:
        value = getattr(importlib.import_module(_EXPORTS[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'gsp_drake.cueing' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted([*globals(), *__all__])
