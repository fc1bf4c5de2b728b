"""
Cueing a braking stop
=====================

A driving simulator turns the vehicle's motion (specific force and angular velocity at the
driver's head) into platform motion that fits the workspace: the classical washout filter
(a Drake Diagram), the closed loop tracking its poses, and a vestibular model applied to the
vehicle's motion and to the platform's. ``gsp-drake cue braking_stop --out DIR`` does the
same; here :func:`~gsp_drake.cueing.report.plan_cue` and
:func:`~gsp_drake.cueing.report.run_cue`.

The braking stop is a hard case for the classical filter: the sustained −6 m/s² needs 38° of
tilt, which the 3 °/s tilt rate limit cannot reach before the car has stopped, so the driver
keeps feeling the braking after the car is at rest.
"""

# %%
import os
from pathlib import Path

import matplotlib.pyplot as plt

from gsp_drake.cueing import figures as plots
from gsp_drake.cueing import report as cue_report
from gsp_drake.cueing.motion_csv import load_manoeuvre

out = Path(os.environ.get("GSP_DRAKE_EXAMPLES_OUT", "gallery_out")) / "cue"
out.mkdir(parents=True, exist_ok=True)
motion = load_manoeuvre("braking_stop")
plan = cue_report.plan_cue(motion, name="braking_stop")
result = cue_report.run_cue(plan)
print(result.metrics["status"], f"{motion.duration:g} s,",
      f"wall time {result.run.wall_time_s:.1f} s")
print(cue_report.summary_table(result.metrics))

# %%
# Surge: the stimulus, the platform and what the driver perceives
# ---------------------------------------------------------------
plots.plot_cue_axis(result.arrays, "surge", out_path=out / "cue_surge.png",
                    title="braking_stop: surge")
fig, ax = plt.subplots(figsize=(11, 8.2))
ax.imshow(plt.imread(out / "cue_surge.png"))
ax.set_axis_off()
fig.tight_layout()
plt.show()
