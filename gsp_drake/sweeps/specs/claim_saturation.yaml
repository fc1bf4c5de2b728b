# Study 2b, the paper's saturation claim: the saturated switching over its boundary delta
# (Case 2), beside the sign version.
scenario: complex_trajectory
controllers: [finite_time_smc_sat]
grid:
  controller.delta: [1.0e-6, 1.0e-5, 1.0e-4, 1.0e-3, 1.0e-2, 1.0e-1]
