"""A run in Meshcat, offline: a self-contained HTML replay (Drake's ``Meshcat`` recording of
the plant's visual geometry through its scene graph and ``MeshcatVisualizer``, saved with
``StaticHtml()``) that plays on a loop from disk, with the desired pose as a ghost platform and
the FK estimate as a frame (``gsp_drake.simulation.view``).

The replay shows ~30 frames per simulated second, not the run's 1000 steps, and at most
``MAX_REPLAY_FRAMES`` frames in all: a longer run gets fewer frames per second (Meshcat
interpolates between them), so that any accepted run's page stays under ``MAX_REPLAY_BYTES``.
"""

import contextlib
import logging
import math
from collections.abc import Iterator
from pathlib import Path

import numpy as np
from pydrake.geometry import Meshcat, MeshcatAnimation
from pydrake.systems.framework import DiagramBuilder

from gsp_drake import files
from gsp_drake.model.plant import add_gsp
from gsp_drake.simulation.closed_loop import Run
from gsp_drake.simulation.view import (
    ESTIMATE,
    GHOST,
    add_scene_extras,
    add_visualizer,
    pose_transform,
)

REPLAY_FRAMES_PER_SECOND = 30.0  # what the eye needs; the run logs 1000 steps a second
# The page's size, measured by tests/test_run_memory.py (and scripts/run_memory_benchmark.py):
# ~2.3 MB fixed (Meshcat's viewer, the meshes) and 1.8-2.0 KB a frame (the platform, 12 leg
# bodies, the ghost and the FK frame, msgpack in base64), whatever the values.
MAX_REPLAY_BYTES = 20 * 10 ** 6
MAX_REPLAY_FRAMES = 6000  # 2.3 MB + 6000 x 2.0 KB = 14.4 MB < MAX_REPLAY_BYTES


@contextlib.contextmanager
def quiet_drake_log(level: int = logging.WARNING) -> Iterator[None]:
    """Drake's log below ``level`` silenced inside the block, its level restored after (the
    replay's ``Meshcat()`` would log "Meshcat listening for connections at http://...": a
    server the replay never serves). pydrake ties its C++ spdlog level to the "drake" Python
    logger."""
    logger = logging.getLogger("drake")
    previous = logger.level
    logger.setLevel(max(level, logger.getEffectiveLevel()))
    try:
        yield
    finally:
        logger.setLevel(previous)


def replay_frames(times: np.ndarray, frames_per_second: float = REPLAY_FRAMES_PER_SECOND,
                  max_frames: int = MAX_REPLAY_FRAMES) -> tuple[float, np.ndarray]:
    """(frame rate, logged sample index of each frame) of a replay of samples at ``times``:
    frame j shows the sample nearest t_0 + j / rate, the last frame the last sample; at most
    ``max_frames`` frames (a long run gets a lower rate, never more frames)."""
    times = np.asarray(times, float)
    if not (np.isfinite(frames_per_second) and frames_per_second > 0):
        raise ValueError(f"frames_per_second = {frames_per_second!r}: must be > 0")
    if isinstance(max_frames, bool) or not isinstance(max_frames, int) or max_frames < 2:
        raise ValueError(f"max_frames = {max_frames!r}: must be an integer >= 2")
    if len(times) == 0:
        raise ValueError("a replay needs at least one logged sample")
    span = float(times[-1] - times[0])
    if span <= 0:
        return float(frames_per_second), np.zeros(1, dtype=np.int64)
    rate = min(float(frames_per_second), (max_frames - 1) / span)
    count = min(max_frames, math.ceil(span * rate - 1e-9) + 1)
    targets = times[0] + np.arange(count) / rate
    index = np.clip(np.searchsorted(times, targets), 1, len(times) - 1)
    nearer_before = targets - times[index - 1] <= times[index] - targets
    index = np.where(nearer_before, index - 1, index)
    index[-1] = len(times) - 1
    return rate, index


def write_replay(run: Run, path: str | Path, frames_per_second: float = REPLAY_FRAMES_PER_SECOND,
                 meshcat: Meshcat | None = None, max_frames: int = MAX_REPLAY_FRAMES
                 ) -> str | Path:
    """Writes ``run`` as a self-contained HTML replay at ``path``; returns the path. The
    replay is made from the run's logs (nothing is simulated again): a plant of the same
    geometry is set to the logged state of each frame (``replay_frames``) and published into
    a Meshcat recording that plays at the run's pace."""
    loop, s = run.loop, run.signals
    rate, frames = replay_frames(s["time"], frames_per_second, max_frames)
    if meshcat is None:
        with quiet_drake_log():
            meshcat = Meshcat()
    builder = DiagramBuilder()
    gsp = add_gsp(builder, loop.gsp.geometry, time_step=loop.scenario.time_step)
    add_visualizer(builder, gsp, meshcat, publish_period=np.inf)
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant_context = gsp.plant.GetMyMutableContextFromRoot(context)
    add_scene_extras(meshcat, loop.geometry, with_estimate="pose_estimate" in s)
    nq = gsp.plant.num_positions()
    meshcat.StartRecording(frames_per_second=rate, set_visualizations_while_recording=False)
    for j, k in enumerate(frames):
        # Drake files a time t under frame floor(t * rate): the frame's middle cannot round
        # down onto the frame before (frame j's own time, j / rate, can).
        t = (j + 0.5) / rate
        context.SetTime(t)
        gsp.plant.SetPositions(plant_context, s["plant_state"][k, :nq])
        diagram.ForcedPublish(context)
        meshcat.SetTransform(GHOST, pose_transform(s["desired_pose"][k]), t)
        if "pose_estimate" in s:
            meshcat.SetTransform(ESTIMATE, pose_transform(s["pose_estimate"][k]), t)
    meshcat.StopRecording()
    recording = meshcat.get_mutable_recording()
    recording.set_loop_mode(MeshcatAnimation.LoopMode.kLoopRepeat)
    recording.set_repetitions(100_000)  # plays on a loop from the page's load
    recording.set_autoplay(True)
    meshcat.PublishRecording()
    files.write_text(path, meshcat.StaticHtml())
    return path
