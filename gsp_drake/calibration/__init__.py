"""Kinematic calibration: the 42-parameter model and its fit, the pose plan, the measurement
files and the report (``gsp-drake calibrate``)."""
