# Case 2 (paper Sec. 4.2): simultaneous translation and rotation. The paper gives no formula;
# ours: sinusoids of 2-3 cm and 2-3 degrees at 0.5-1 Hz about a pose 2 cm above home. The plant
# starts at rest at the home pose, so the initial error is the 2 cm offset plus the sinusoids'
# values at t = 0.
description: combined translation and rotation, constant (0, 0, 10) N disturbance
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
uncertainty:
  mass_scale: 1.2
