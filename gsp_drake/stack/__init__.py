"""The controller stack: the FK estimator, the leg-space dynamics model, the desired
trajectory and the controller, wired as one subsystem with the station's ports on its other
side. Depends on ``gsp_drake.control`` and below."""
