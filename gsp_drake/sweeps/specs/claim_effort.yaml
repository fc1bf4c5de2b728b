# Study 2c, the paper's effort claim: the proposed controller's control effort (Case 2) over
# the loop's time step and the switching gain d0 (LSM spends k3^2 * 2 s = 1800 N^2 s a leg).
scenario: complex_trajectory
controllers: [finite_time_smc]
grid:
  time_step: [0.00025, 0.0005, 0.001, 0.002]
  controller.d0: [6.0, 12.0, 24.0, 48.0]
