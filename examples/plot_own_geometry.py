"""
Your own geometry
=================

A platform is a :class:`~gsp_drake.geometry.GspGeometry`: its twelve joint centres, its home
pose, masses and stroke. Every field left out takes the paper's Table 1 value, and the model
(the SDF and its MultibodyPlant), the kinematics and the controllers' model are all derived
from it, so they cannot disagree. Bad values raise a ``ValueError`` naming the field.

The same geometry as a file: ``GspGeometry.from_yaml("my_platform.yaml")`` (the keys of
``models/gsp_table1.yaml``), or ``--geometry my_platform.yaml`` on any command.
"""

# %%
# A 3-3-like platform, heavier, with a shorter stroke
# ---------------------------------------------------
import matplotlib.pyplot as plt
import numpy as np

import gsp_drake
from gsp_drake import build_closed_loop, inverse_kinematics, load_scenario, simulate

angles_a = np.deg2rad([-15, 15, 105, 135, 225, 255])
angles_b = np.deg2rad([-45, 45, 75, 165, 195, 285])
base = np.column_stack([0.8 * np.cos(angles_a), 0.8 * np.sin(angles_a), np.zeros(6)])
top = np.column_stack([0.35 * np.cos(angles_b), 0.35 * np.sin(angles_b), np.zeros(6)])
geometry = gsp_drake.GspGeometry(base_points=base, platform_points=top,
                                 home_position=[0.0, 0.0, 0.9], platform_mass=3.0,
                                 stroke_limits=[0.8, 1.3])
print("home leg lengths (m):", np.round(geometry.home_leg_lengths, 4))
print(f"home condition number of the leg Jacobian: {geometry.home_condition_number:.2f}")

# %%
# A bad value is refused by name
# ------------------------------
try:
    gsp_drake.GspGeometry(base_points=base, platform_points=top, home_position=[0, 0, 2.0])
except ValueError as error:
    print("ValueError:", error)

# %%
# Inverse kinematics, and a closed-loop run on this platform
# ----------------------------------------------------------
# The PD controller needs no model, so no FK initializer is trained for the new geometry
# (a controller that uses the model would train one on first use, ~30 s, and cache it).
lift = np.linspace(0.0, 0.05, 6)
r = inverse_kinematics(geometry, geometry.home_position + np.outer(lift, [0, 0, 1]),
                       np.tile(geometry.home_quaternion, (6, 1)))
print("leg 1 length as the platform rises by 0-5 cm:", np.round(r[:, 0], 4))

scenario = load_scenario("complex_trajectory")
scenario.duration = 1.0
run = simulate(build_closed_loop(scenario, "pd", geometry=geometry))

fig, (top_view, legs) = plt.subplots(1, 2, figsize=(10, 4))
top_view.plot(*np.vstack([base, base[:1]])[:, :2].T, "o-", color="grey", label="base joints")
top_view.plot(*np.vstack([top, top[:1]])[:, :2].T, "o-", color="tab:blue",
              label="platform joints (home)")
for a, b in zip(base, top):
    top_view.plot([a[0], b[0]], [a[1], b[1]], color="tab:orange", lw=1)
top_view.set(aspect="equal", title="seen from above (m)")
top_view.legend(loc="lower left", fontsize=8)
s = run.signals
legs.plot(s["time"], s["leg_lengths"], lw=1)
legs.axhline(geometry.stroke_limits[0], color="k", ls=":", lw=0.8)
legs.set(xlabel="t (s)", ylabel="leg length (m)",
         title=f"Case 2 with PD on this platform: {run.status}")
fig.tight_layout()
plt.show()
