"""
A sweep on Dask and its heatmap
===============================

A sweep is a YAML spec: a scenario, controllers, and a grid over the scenario's dotted field
names (and controller parameters); ``gsp-drake sweep SPEC --out DIR`` runs it on a Dask
cluster, one row per run in ``DIR/results.csv``, resumable. From Python it is
:func:`~gsp_drake.sweeps.sweep.run_sweep`. Each worker builds one Diagram per structure and
reruns it with a new Context for the values a Context holds (here the mass scale and the
step force), so the nine runs below build one Diagram per worker.

Case 3 with the linear sliding mode: the plant's mass scale against the size of the step at
t = 1 s, on a local cluster of one worker.
"""

# %%
import json
import os
import shutil
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from gsp_drake.sweeps.sweep import read_results, run_sweep

out = Path(os.environ.get("GSP_DRAKE_EXAMPLES_OUT", "gallery_out")) / "sweep"
SPEC = """\
scenario: disturbance_step
controllers: [linear_smc]
grid:
  uncertainty.mass_scale: [0.8, 1.2, 1.6]
  disturbance.step_force: [[0.0, 0.0, 0.0], [0.0, 0.0, 50.0], [0.0, 0.0, 100.0]]
"""

# %%
# Dask's worker processes start by importing this script again (Python's "spawn"), so what
# runs is under the ``__main__`` guard, as in any script that starts a process pool.
if __name__ == "__main__":
    shutil.rmtree(out, ignore_errors=True)  # a fresh study each time (the same spec resumes)
    out.mkdir(parents=True)
    (out / "robustness_small.yaml").write_text(SPEC)
    results = run_sweep(out / "robustness_small.yaml", out / "results", workers=1)

# %%
# The heatmap: the final-second tracking error of every cell
# ----------------------------------------------------------
if __name__ == "__main__":
    rows = read_results(results)
    masses = sorted({float(r["uncertainty.mass_scale"]) for r in rows})
    steps = sorted({json.loads(r["disturbance.step_force"])[2] for r in rows})
    error = np.full((len(steps), len(masses)), np.nan)
    for r in rows:
        i = steps.index(json.loads(r["disturbance.step_force"])[2])
        error[i, masses.index(float(r["uncertainty.mass_scale"]))] = \
            float(r["average_tracking_error_m"])

    fig, ax = plt.subplots(figsize=(6, 4))
    image = ax.imshow(np.log10(error), origin="lower", cmap="viridis")
    for (i, j), value in np.ndenumerate(error):
        ax.text(j, i, f"{value:.1e}", ha="center", va="center", color="w", fontsize=9)
    ax.set(xticks=range(len(masses)), xticklabels=[f"{m:g}" for m in masses],
           yticks=range(len(steps)), yticklabels=[f"{s:g}" for s in steps],
           xlabel="plant mass / model mass", ylabel="step force (N)",
           title="Case 3, linear_smc: final-second error (m)")
    fig.colorbar(image, label="log10 error (m)")
    fig.tight_layout()
    plt.show()
    print(f"{len(rows)} runs in {results}")
