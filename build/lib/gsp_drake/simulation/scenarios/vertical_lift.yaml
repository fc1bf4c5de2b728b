# Case 1 (paper Sec. 4.1): the platform rises vertically, all desired leg lengths equal.
# Our choices (the paper gives none): the plant starts at rest at the home pose (z = 1.0 m);
# the desired pose starts 2 cm higher (the initial error a convergence time needs) and rises a
# further 6 cm by a quintic smooth step over 0.2-1.0 s, then holds.
description: vertical lift, constant (0, 0, 10) N disturbance
duration: 2.0
time_step: 0.001
fk_mode: warm
trajectory:
  z:
    - {kind: constant, amplitude: 0.02}
    - {kind: ramp, amplitude: 0.06, start: 0.2, duration: 0.8}
disturbance:
  force: [0.0, 0.0, 10.0]
  torque: [0.0, 0.0, 0.0]
uncertainty:
  mass_scale: 1.2
