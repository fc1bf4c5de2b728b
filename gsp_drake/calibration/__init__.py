"""Kinematic calibration: the 42-parameter model and its fit (``model``), the pose plan
(``plan``), the measurement files (``files``) and the report (``gsp-drake calibrate``).

The entry points (``calibrate_measurements``, ``write_pose_plan``,
``write_simulated_measurements``) are imported when first used (PEP 562), so that importing
the package loads no Drake.
"""

from gsp_drake.lazy import lazy_exports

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


__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
