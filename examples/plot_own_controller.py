"""
Your own controller in 20 lines
===============================

A controller is one class: subclass :class:`~gsp_drake.control.base.LegController` and
implement ``forces(context, e1, e2)``, the six leg forces from the leg errors
e1 = r - r_g and e2 = ṙ - ṙ_g. With ``uses_model = True`` (the default) the closed loop adds
the FK estimator and the leg-space model, and ``self.dynamics(context)`` gives the nominal
A0, B0 ṙ and C0 at the estimated pose.

This one is the paper's PD plus the model's gravity term C0 (the static-equilibrium forces),
which the paper's PD lacks: its steady error (the gravity load over K_p) goes away.
"""

# %%
# The controller
# --------------
import matplotlib.pyplot as plt
import numpy as np

from gsp_drake import LegController, build_closed_loop, load_scenario, simulate


class GravityPd(LegController):
    """PD on the leg errors plus the nominal model's gravity term C0."""

    label = "gravity PD"

    def forces(self, context, e1, e2):
        return self.dynamics(context).C - 800.0 * e1 - 20.0 * e2


# %%
# Case 2, one second, against the shipped PD
# -------------------------------------------
scenario = load_scenario("complex_trajectory")
scenario.duration = 1.0
runs = {"pd (the paper's)": simulate(build_closed_loop(scenario, "pd")),
        "GravityPd": simulate(build_closed_loop(scenario, GravityPd()))}

fig, ax = plt.subplots(figsize=(8, 3.5))
for name, run in runs.items():
    s = run.signals
    error = np.abs(s["leg_lengths"] - s["desired_leg_lengths"]).mean(axis=1)
    ax.semilogy(s["time"], error, label=name)
    print(f"{name:18s} {run.status}: mean leg error over the last 0.5 s "
          f"{error[s['time'] > 0.5].mean():.2e} m, wall time {run.wall_time_s:.2f} s")
ax.set(xlabel="t (s)", ylabel="|r - r_g|, mean of six legs (m)",
       title="Case 2: the shipped PD and a PD with gravity compensation")
ax.grid(True, which="both", lw=0.3)
ax.legend()
fig.tight_layout()
plt.show()
