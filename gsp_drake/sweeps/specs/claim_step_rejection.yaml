# Study 2a, the paper's step-rejection claim: the proposed controller under the Case 3 step,
# over its switching gain d0 and the step force (z, N).
scenario: disturbance_step
controllers: [finite_time_smc]
grid:
  controller.d0: [24.0, 48.0, 96.0, 192.0, 384.0]
  disturbance.step_force: [[0.0, 0.0, 0.0], [0.0, 0.0, 50.0], [0.0, 0.0, 100.0],
                           [0.0, 0.0, 200.0]]
