"""Kinematic calibration: the 42-parameter model and its fit (``model``), the pose plan
(``plan``), the measurement files (``files``) and the report (``gsp-drake calibrate``).

The entry points (``calibrate_measurements``, ``write_pose_plan``,
``write_simulated_measurements``) are imported when first used (PEP 562), so that importing
the package loads no Drake.
"""

import importlib

# Each public name and the module that defines it.
_EXPORTS = {
    "calibrate_measurements": "gsp_drake.calibration.report",
    "write_pose_plan": "gsp_drake.calibration.report",
    "write_simulated_measurements": "gsp_drake.calibration.report",
    "CalibrationStudy": "gsp_drake.calibration.report",
    "SimulatedMeasurements": "gsp_drake.calibration.report",
    "Measurements": "gsp_drake.calibration.model",
    "NoiseModel": "gsp_drake.calibration.model",
    "PosePlan": "gsp_drake.calibration.plan",
    "plan_poses": "gsp_drake.calibration.plan",
    "read_measurements": "gsp_drake.calibration.files",
    "write_measurements": "gsp_drake.calibration.files",
}
__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> object:
    """The public name ``name``, imported from its module on first use."""
    if name in _EXPORTS:
        value = getattr(importlib.import_module(_EXPORTS[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'gsp_drake.calibration' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted([*globals(), *__all__])
