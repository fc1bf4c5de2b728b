"""The platform in Meshcat: the scene's extras (a translucent ghost of the desired platform, the
FK estimate's frame, a camera that frames the platform) and, for a live view, a system that
moves them during a run."""

import numpy as np
from pydrake.common.eigen_geometry import Quaternion
from pydrake.geometry import Cylinder, Meshcat, MeshcatVisualizer, MeshcatVisualizerParams, Rgba
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.framework import Context, DiagramBuilder, LeafSystem

from gsp_drake.geometry import GspGeometry
from gsp_drake.model.plant import GspPlant

GHOST = "/desired_platform"
ESTIMATE = "/fk_estimate"


def pose_transform(vector: np.ndarray) -> RigidTransform:
    """RigidTransform of (p, quaternion w-x-y-z)."""
    q = np.asarray(vector[3:], float)
    return RigidTransform(Quaternion(q / np.linalg.norm(q)), np.asarray(vector[:3], float))


def add_scene_extras(meshcat: Meshcat, geometry: GspGeometry, with_estimate: bool = True) -> None:
    """The ghost platform (translucent green, slightly wider and thicker than the platform so
    that its rim shows while tracking), the estimate's frame (a triad), and a camera that
    frames the platform."""
    radius = 1.1 * np.max(np.linalg.norm(geometry.platform_points[:, :2], axis=1))
    meshcat.SetObject(GHOST, Cylinder(1.12 * radius, 0.03), Rgba(0.1, 0.9, 0.3, 0.3))
    if with_estimate:
        # x and y reach past the platform's rim, z stands above it.
        for axis, rgba, R, length in (
                ("x", Rgba(0.9, 0.1, 0.1, 1), RotationMatrix.MakeYRotation(np.pi / 2),
                 1.2 * radius),
                ("y", Rgba(0.1, 0.8, 0.1, 1), RotationMatrix.MakeXRotation(-np.pi / 2),
                 1.2 * radius),
                ("z", Rgba(0.1, 0.2, 0.9, 1), RotationMatrix(), 0.4 * radius)):
            path = f"{ESTIMATE}/{axis}"
            meshcat.SetObject(path, Cylinder(0.006, length), rgba)
            meshcat.SetTransform(path, RigidTransform(R, R.matrix() @ [0, 0, length / 2]))
    home = np.asarray(geometry.home_position, float)
    meshcat.SetCameraPose(camera_in_world=home + [1.2, -1.1, 0.3],
                          target_in_world=home - [0.0, 0.0, 0.42])


class GhostUpdater(LeafSystem):
    """Moves the ghost to the desired pose and the triad to the FK estimate in a live Meshcat
    view, every ``period`` s (a publish: it changes nothing in the run).

    .. pydrake_system::

        name: GhostUpdater
        input_ports:
        - desired_pose
        - pose_estimate (optional)
    """

    def __init__(self, meshcat: Meshcat, period: float = 1 / 30, with_estimate: bool = True
                 ) -> None:
        super().__init__()
        self._meshcat = meshcat
        self.desired_pose_input = self.DeclareVectorInputPort("desired_pose", 7)
        self.pose_estimate_input = self.DeclareVectorInputPort("pose_estimate", 7) \
            if with_estimate else None
        self.DeclarePeriodicPublishEvent(period, 0.0, self._publish)
        self.DeclareInitializationPublishEvent(self._publish)

    def _publish(self, context: Context) -> None:
        self._meshcat.SetTransform(GHOST, pose_transform(self.desired_pose_input.Eval(context)))
        if self.pose_estimate_input is not None:
            self._meshcat.SetTransform(ESTIMATE,
                                       pose_transform(self.pose_estimate_input.Eval(context)))


def add_visualizer(builder: DiagramBuilder, gsp: GspPlant, meshcat: Meshcat,
                   publish_period: float | None = None) -> MeshcatVisualizer:
    """Drake's MeshcatVisualizer on the plant's scene graph (illustration geometry)."""
    params = MeshcatVisualizerParams()
    if publish_period is not None:
        params.publish_period = publish_period
    return MeshcatVisualizer.AddToBuilder(builder, gsp.scene_graph, meshcat, params)
