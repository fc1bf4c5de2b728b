"""Motion cueing: the classical washout, vehicle motion files, the vestibular model, the
workspace fit of a cueing filter, and the cue run with its report.

``cue`` (``gsp-drake cue``) and the cue run's types are imported when first used (PEP 562), so
that importing the package loads no Drake.
"""

from gsp_drake.lazy import lazy_exports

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


__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
