"""
Calibration from a simulated campaign
=====================================

A built hexapod never matches its drawing. ``gsp-drake calibrate`` identifies the 42
parameters of the kinematic model (per leg the base joint, the platform joint and the offset
of the encoder's zero) from measured poses and leg readings. Here the whole campaign in
Python: a "built" platform (Table 1 with its joints moved by up to 2 mm and offsets of up
to 1 mm), 30 poses planned for observability, a tracker with 10 µm and 20 µrad of noise,
the fit, and the held-out check, as ``calibrate plan``, ``calibrate simulate`` and
``calibrate`` do.
"""

# %%
import os
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from gsp_drake import GspGeometry
from gsp_drake.calibration import model as calibration
from gsp_drake.calibration import plan as planning
from gsp_drake.calibration import report as calibration_report

out = Path(os.environ.get("GSP_DRAKE_EXAMPLES_OUT", "gallery_out")) / "calibration"
out.mkdir(parents=True, exist_ok=True)
rng = np.random.default_rng(1)
nominal = GspGeometry.default()
truth = calibration.perturbed_geometry(nominal, rng)  # the platform as built
plan = planning.plan_poses(nominal, 30, rng)
print(f"30 poses planned: observability index O1 {plan.observability_index:.3g}, "
      f"condition number {plan.condition_number:.3g}")
noise = calibration.NoiseModel(position_std=1e-5, orientation_std=2e-5, reading_std=1e-6)
measured = calibration.simulate_measurements(truth, plan.positions, plan.quaternions,
                                             noise=noise, rng=rng)
study = calibration_report.run_study(nominal, measured, noise=noise)
held = study.validation
print(f"held-out FK position error: before {held['before']['position_rms_m'] * 1e3:.2f} mm "
      f"RMS, after {held['after']['position_rms_m'] * 1e6:.1f} µm RMS "
      f"(fit: {study.fit_seconds * 1e3:.0f} ms)")

# %%
# Every parameter's error, before and after
# -----------------------------------------
true_theta = calibration.parameters_of(truth)
before = np.abs(study.result.nominal - true_theta)
after = np.abs(study.result.theta - true_theta)
fig, ax = plt.subplots(figsize=(10, 3.5))
ax.semilogy(1e3 * before, "o", ms=4, label="nominal geometry")
ax.semilogy(1e3 * after, "o", ms=4, label="calibrated")
ax.semilogy(1e3 * study.result.standard_deviations, "_", color="k", ms=8,
            label="predicted standard deviation")
ax.set(xlabel="parameter (7 per leg: base joint, platform joint, offset)",
       ylabel="|error| (mm)", title="42 parameters of the built platform")
ax.legend(fontsize=8)
ax.grid(True, which="both", lw=0.3)
fig.tight_layout()
plt.show()

# %%
# The command's own figure
# ------------------------
calibration_report.plot_study(study, out / "calibration.png")
fig, ax = plt.subplots(figsize=(10, 6))
ax.imshow(plt.imread(out / "calibration.png"))
ax.set_axis_off()
fig.tight_layout()
plt.show()
