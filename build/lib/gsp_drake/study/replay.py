"""A run in Meshcat, offline: a self-contained HTML replay (Drake's ``Meshcat`` recording of
the plant's visual geometry through its scene graph and ``MeshcatVisualizer``, saved with
``StaticHtml()``) that plays on a loop from disk, with the desired pose as a ghost platform and
the FK estimate as a frame (``gsp_drake.simulation.view``)."""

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


def write_replay(run: Run, path, frames_per_second=50.0, meshcat: Meshcat | None = None):
    """Writes ``run`` as a self-contained HTML replay at ``path``; returns the path. The
    replay is made from the run's logs (nothing is simulated again): a plant of the same
    geometry is set to each logged state and published into a Meshcat recording."""
    loop, s = run.loop, run.signals
    meshcat = meshcat or Meshcat()
    builder = DiagramBuilder()
    gsp = add_gsp(builder, loop.gsp.geometry, time_step=loop.scenario.time_step)
    add_visualizer(builder, gsp, meshcat, publish_period=np.inf)
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant_context = gsp.plant.GetMyMutableContextFromRoot(context)
    add_scene_extras(meshcat, loop.geometry, with_estimate="pose_estimate" in s)
    nq = gsp.plant.num_positions()
    times = s["time"]
    stride = max(1, int(round(1.0 / (frames_per_second * loop.scenario.time_step))))
    meshcat.StartRecording(frames_per_second=frames_per_second,
                           set_visualizations_while_recording=False)
    for k in sorted(set(range(0, len(times), stride)) | {len(times) - 1}):
        t = float(times[k])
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
