# Study 1, robustness map: Case 3 (disturbance step at 1 s) with every controller, over the
# plant's mass scale (the controllers' model stays nominal) and the step force (z, N).
scenario: disturbance_step
controllers: [pd, adaptive_pid, linear_smc, finite_time_smc, finite_time_smc_sat]
grid:
  uncertainty.mass_scale: [0.6, 0.8, 1.0, 1.2, 1.5, 2.0]
  disturbance.step_force: [[0.0, 0.0, 0.0], [0.0, 0.0, 50.0], [0.0, 0.0, 100.0],
                           [0.0, 0.0, 150.0], [0.0, 0.0, 200.0]]
