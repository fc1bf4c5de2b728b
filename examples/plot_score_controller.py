"""
Scoring a controller
====================

``gsp-drake score --controller C --out DIR`` runs one fixed battery per controller (30 runs:
Case 2, Case 3 with three steps, a robustness grid, sensor faults) and writes a scorecard
beside the paper's five, computed by the same battery. Here two parts of that battery,
Case 2 and the Case 3 steps, for the super-twisting controller, through the same code
(:func:`~gsp_drake.scoring.battery.battery_sweeps`, :func:`~gsp_drake.sweeps.sweep.run_studies`,
:func:`~gsp_drake.scoring.battery.score`), against the reference rows shipped with the package.
"""

# %%
import os
import shutil
from pathlib import Path

import matplotlib.pyplot as plt

from gsp_drake.scoring import battery, scorecard
from gsp_drake.sweeps import sweep

controller = "super_twisting"
out = Path(os.environ.get("GSP_DRAKE_EXAMPLES_OUT", "gallery_out")) / "score"

# Dask's worker processes import this script again (Python's "spawn"): what runs is under
# the ``__main__`` guard.
if __name__ == "__main__":
    shutil.rmtree(out, ignore_errors=True)
    parts = battery.battery_sweeps(controller, parts=("case2", "case3"))
    results = sweep.run_studies([(s, out / part) for part, s in parts.items()], workers=1,
                                plots=False)
    card = battery.score(controller, dict(zip(parts, results)))
    print({k: v for k, v in card.row.items() if v is not None})
    print("goals met:", battery.meets_goals(card.row))

# %%
# Beside the paper's five (their rows are the same battery's, shipped)
# --------------------------------------------------------------------
if __name__ == "__main__":
    metrics = ("case2_error_m", "case2_effort_N2s", "case2_force_tv_N", "case3_step100_error_m")
    rows = [card.row] + scorecard.read_reference()
    fig, axes = plt.subplots(1, len(metrics), figsize=(13, 3.6))
    for ax, metric in zip(axes, metrics):
        names = [r["controller"] for r in rows]
        values = [r[metric] for r in rows]
        colors = ["tab:brown" if n == controller else "0.6" for n in names]
        ax.barh(names, values, color=colors)
        ax.axvline(battery.GOALS[metric], color="k", ls="--", lw=1, label="goal")
        ax.set(xscale="log", title=metric)
        ax.invert_yaxis()
    axes[0].legend(loc="lower right")
    fig.tight_layout()
    plt.show()
    print("reference rows:", [r["controller"] for r in rows[1:]], "| failed runs:",
          card.row["failed_runs"], "| all goals:", all(battery.meets_goals(card.row).values()))
