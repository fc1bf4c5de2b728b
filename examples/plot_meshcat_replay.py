"""
A Meshcat replay
================

:func:`~gsp_drake.simulation.replay.write_replay` turns any run into a self-contained HTML file:
Drake's Meshcat recording of the plant's scene graph, made from the run's logs (nothing is
simulated again), which opens from disk with no network and loops. The desired pose is the
translucent green ghost platform, the FK estimate the red-green-blue frame. On the command
line: ``gsp-drake simulate ... --html``.

Here Case 3 (the 100 N step at t = 1 s) with the super-twisting controller.
"""

# %%
import os
from pathlib import Path

import matplotlib.pyplot as plt

from gsp_drake import build_closed_loop, load_scenario, simulate
from gsp_drake.simulation.replay import write_replay

out = Path(os.environ.get("GSP_DRAKE_EXAMPLES_OUT", "gallery_out")) / "replay"
out.mkdir(parents=True, exist_ok=True)
run = simulate(build_closed_loop(load_scenario("disturbance_step"), "super_twisting"))
replay = write_replay(run, out / "replay_disturbance_step.html")
print(f"{run.status}; wrote {replay.name}: {replay.stat().st_size / 1e6:.1f} MB")

# %%
# The replay (drag to turn the view; "Open Controls" has the animation's time scrubber):
#
# .. raw:: html
#
#    <iframe class="gsp-replay" src="../_static/replays/replay_disturbance_step.html"
#            title="Case 3 replay" loading="lazy"></iframe>
#
# And the same run's platform height against the desired one:
s = run.signals
fig, ax = plt.subplots(figsize=(8, 3))
ax.plot(s["time"], 1e3 * s["desired_pose"][:, 2], "--", label="desired")
if "pose_estimate" in s:
    ax.plot(s["time"], 1e3 * s["pose_estimate"][:, 2], label="FK estimate")
ax.axvline(1.0, color="k", lw=0.6, ls=":")
ax.set(xlabel="t (s)", ylabel="z (mm)", title="Case 3: the step at t = 1 s")
ax.legend()
fig.tight_layout()
plt.show()

# The gallery's thumbnail: the replay as headless Chromium shows it (docs/figures/replay.png).
# sphinx_gallery_thumbnail_path = "figures/replay.png"
