"""Studies on top of the closed loop and the kinematics: the paper's metrics, Cases 1-3 runs
and their tables and figures, and the forward-kinematics study (Case 4). Depends on
``gsp_drake.simulation`` and below."""
