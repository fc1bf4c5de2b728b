"""The paper's numbers (Jing & Yu 2025, Tables 2 and 3, Case 2, legs 1-6) and its cases."""

CASES = ("vertical_lift", "complex_trajectory", "disturbance_step")  # Cases 1-3, Sec. 4
# The paper's five controllers, in its order: what ``reproduce``, Tables 2-3 and the reference
# metrics run. Shipped, registered or installed controllers beyond these change none of them.
PAPER_CONTROLLERS = ("pd", "adaptive_pid", "linear_smc", "finite_time_smc",
                     "finite_time_smc_sat")
PAPER_TABLE2_ERROR = {
    "adaptive_pid": [0.0105, 0.0100, 0.0112, 0.0099, 0.0096, 0.0114],
    "pd": [0.0105, 0.0098, 0.0122, 0.0092, 0.0086, 0.0125],
    "finite_time_smc": [9.89e-4, 9.33e-4, 1.06e-3, 8.84e-4, 1.07e-3, 7.87e-4],
    "linear_smc": [7.70e-4, 8.03e-4, 7.17e-4, 7.69e-4, 7.41e-4, 7.26e-4],
}
PAPER_TABLE2_CONVERGENCE = {
    "adaptive_pid": [63, 64, 61, 66, 59, 54], "pd": [101, 107, 53, 63, 60, 44],
    "finite_time_smc": [198, 191, 186, 139, 166, 325],
    "linear_smc": [490, 264, 608, 485, 566, 513],
}
PAPER_TABLE3_EFFORT = {
    "adaptive_pid": [157.83, 164.24, 105.09, 70.81, 68.54, 104.82],
    "pd": [157.05, 163.37, 104.25, 70.62, 68.10, 103.77],
    "finite_time_smc": [180.68, 182.88, 186.74, 195.37, 195.14, 185.32],
    "linear_smc": [1810, 1810, 1830, 1840, 1850, 1830],
}
