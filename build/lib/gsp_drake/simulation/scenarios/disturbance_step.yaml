# Case 3 (paper Sec. 4.3): the Case 2 trajectory; at t = 1 s the disturbance on the platform
# steps from (0, 0, 10) N with no torque to (0, 0, 100) N with torque (0, 0, 10) N m. The
# trajectory and initial error are those of complex_trajectory.
description: complex trajectory, disturbance step at t = 1 s
duration: 2.0
time_step: 0.001
fk_mode: warm
trajectory:
  x:
    - {kind: sine, amplitude: 0.03, frequency: 0.5, phase: 0.0}
  y:
    - {kind: sine, amplitude: 0.02, frequency: 0.8, phase: 1.0}
  z:
    - {kind: constant, amplitude: 0.02}
    - {kind: sine, amplitude: 0.02, frequency: 1.0, phase: 0.5}
  roll:
    - {kind: sine, amplitude: 0.0524, frequency: 0.6, phase: 0.0}
  pitch:
    - {kind: sine, amplitude: 0.0349, frequency: 0.9, phase: 0.7}
  yaw:
    - {kind: sine, amplitude: 0.0524, frequency: 0.5, phase: 1.2}
disturbance:
  force: [0.0, 0.0, 10.0]
  torque: [0.0, 0.0, 0.0]
  step_time: 1.0
  step_force: [0.0, 0.0, 100.0]
  step_torque: [0.0, 0.0, 10.0]
uncertainty:
  mass_scale: 1.2
