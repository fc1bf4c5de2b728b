"""The platform in Drake: a discrete (SAP) MultibodyPlant loaded from the SDF of a
``GspGeometry`` (``gsp_drake.model.sdf``), typed handles to its bodies and joints, assembly
into a closed state, and what the plant says about its legs.
"""

import dataclasses
import math
from pathlib import Path

import numpy as np
from numba import njit
from pydrake.geometry import SceneGraph
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlant, MultibodyPlantConfig
from pydrake.multibody.tree import (
    JacobianWrtVariable,
    ModelInstanceIndex,
    PrismaticJoint,
    RigidBody,
    UniversalJoint,
)
from pydrake.systems.framework import Context, DiagramBuilder

from gsp_drake.geometry import GspGeometry
from gsp_drake.kinematics.poses import leg_vectors
from gsp_drake.kinematics.rotations import rotation_matrix_of
from gsp_drake.model.sdf import default_sdf_path, leg_frame_rotations, make_sdf

__all__ = ["TIME_STEP", "GspPlant", "add_gsp", "loop_closure_gaps_from_positions",
           "make_plant", "worst_gap"]

TIME_STEP = 1e-3
"""The plant's (and the loop's) default period: 1 ms (s)."""


@njit(cache=True)
def loop_closure_gaps_from_positions(q: np.ndarray, R_BL: np.ndarray, base_points: np.ndarray,
                                     platform_points: np.ndarray, r_home: np.ndarray,
                                     universal_q: np.ndarray, prismatic_q: np.ndarray,
                                     platform_q: np.ndarray) -> np.ndarray:
    """|p_WBi(leg) - p_WBi(platform)| (6,) from the plant's positions q, compiled: the ball
    centre on leg i is A_i + R_BL_i Rx(θ1) Ry(θ2) e_z (r_home_i + q_prismatic_i), on the platform
    p_WPo + R_WP p_PoBi_P. ``GspPlant.loop_closure_gaps`` is the same from the plant's body poses
    (the reference the tests compare with)."""
    qw, qx, qy, qz = (q[platform_q[0]], q[platform_q[1]], q[platform_q[2]], q[platform_q[3]])
    norm = math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
    qw, qx, qy, qz = qw / norm, qx / norm, qy / norm, qz / norm
    R = rotation_matrix_of(qw, qx, qy, qz)
    gaps = np.empty(6)
    for i in range(6):
        t1, t2 = q[universal_q[i, 0]], q[universal_q[i, 1]]
        r = r_home[i] + q[prismatic_q[i]]
        # Rx(θ1) Ry(θ2) e_z = (sin θ2, -sin θ1 cos θ2, cos θ1 cos θ2)
        u0, u1, u2 = math.sin(t2), -math.sin(t1) * math.cos(t2), math.cos(t1) * math.cos(t2)
        squared = 0.0
        for k in range(3):  # written out: BLAS calls cost more than these products
            on_leg = base_points[i, k] + r * (R_BL[i, k, 0] * u0 + R_BL[i, k, 1] * u1 +
                                              R_BL[i, k, 2] * u2)
            on_platform = q[platform_q[4 + k]] + R[k, 0] * platform_points[i, 0] + \
                R[k, 1] * platform_points[i, 1] + R[k, 2] * platform_points[i, 2]
            squared += (on_leg - on_platform) ** 2
        gaps[i] = math.sqrt(squared)
    return gaps


@njit(cache=True)
def worst_gap(gaps: np.ndarray) -> float:
    """The largest of ``gaps``, NaN if any is NaN (a diverged state is never within a
    limit)."""
    worst = -math.inf
    for gap in gaps:
        if gap != gap:
            return math.nan
        worst = max(worst, gap)
    return worst


@dataclasses.dataclass
class GspPlant:
    """Handles into a finalized plant holding one platform model, and the index arrays that
    map the model's coordinates: the platform's 7 positions (quaternion w-x-y-z, then p_WPo),
    each universal joint's 2 and each prismatic joint's 1.

    Attributes:
        geometry: the platform the plant was built from.
        plant: the finalized discrete MultibodyPlant.
        scene_graph: its SceneGraph.
        model_instance: the platform's model instance.
        platform: the platform body.
        lower: the six lower leg sections (on the universal joints).
        upper: the six upper sections (on the prismatic joints; their origins are the ball
            centres).
        universal: the six universal joints.
        prismatic: the six actuated prismatic joints.
        R_BL: (6, 3, 3) the leg frames' rotations (the universal joints' base frames).
        universal_position_indices: (6, 2) each universal joint's positions in q.
        universal_velocity_indices: (6, 2) each universal joint's velocities in v.
        platform_position_indices: (7,) the platform's quaternion and position in q.
    """

    geometry: GspGeometry
    plant: MultibodyPlant
    scene_graph: SceneGraph
    model_instance: ModelInstanceIndex
    platform: RigidBody
    lower: list[RigidBody]
    upper: list[RigidBody]
    universal: list[UniversalJoint]
    prismatic: list[PrismaticJoint]
    R_BL: np.ndarray = dataclasses.field(init=False)
    universal_position_indices: np.ndarray = dataclasses.field(init=False)
    universal_velocity_indices: np.ndarray = dataclasses.field(init=False)
    platform_position_indices: np.ndarray = dataclasses.field(init=False)

    def __post_init__(self) -> None:
        self.R_BL = leg_frame_rotations(self.geometry)  # = the universal joints' base frames
        self.universal_position_indices = np.array(
            [[j.position_start(), j.position_start() + 1] for j in self.universal])
        self.universal_velocity_indices = np.array(
            [[j.velocity_start(), j.velocity_start() + 1] for j in self.universal])
        start = self.platform.floating_positions_start()
        self.platform_position_indices = np.arange(start, start + 7)

    @property
    def home_leg_lengths(self) -> np.ndarray:
        """The six leg lengths at home (m), where every prismatic coordinate is zero."""
        return self.geometry.home_leg_lengths

    def prismatic_position_indices(self) -> np.ndarray:
        """The prismatic joints' places in the plant's positions q.

        Returns:
            Six indices, legs 1..6.
        """
        return np.array([j.position_start() for j in self.prismatic])

    def prismatic_velocity_indices(self) -> np.ndarray:
        """The prismatic joints' places in the plant's velocities v.

        Returns:
            Six indices, legs 1..6.
        """
        return np.array([j.velocity_start() for j in self.prismatic])

    def leg_lengths(self, context: Context) -> np.ndarray:
        """The leg lengths r_i = r_home_i + q_prismatic_i from the plant's state.

        Args:
            context: the plant's Context.

        Returns:
            r (6,) (m).
        """
        q = self.plant.GetPositions(context)
        return self.home_leg_lengths + q[self.prismatic_position_indices()]

    def leg_velocities(self, context: Context) -> np.ndarray:
        """The leg velocities (the prismatic joints' rates) from the plant's state.

        Args:
            context: the plant's Context.

        Returns:
            ṙ (6,) (m/s).
        """
        return self.plant.GetVelocities(context)[self.prismatic_velocity_indices()]

    def platform_pose(self, context: Context) -> tuple[np.ndarray, np.ndarray]:
        """The platform's pose in the world from the plant.

        Args:
            context: the plant's Context.

        Returns:
            (p_WPo_W (3,), the quaternion of R_WP (4,) with w >= 0).
        """
        X_WP = self.plant.EvalBodyPoseInWorld(context, self.platform)
        q = X_WP.rotation().ToQuaternion().wxyz()
        return X_WP.translation().copy(), q * (1.0 if q[0] >= 0 else -1.0)

    def ball_points(self, context: Context) -> tuple[np.ndarray, np.ndarray]:
        """The ball centres as the legs carry them and as the platform does.

        Args:
            context: the plant's Context.

        Returns:
            (on the legs: the upper_i origins, on the platform), each p_WBi (6, 3) (m).
        """
        return self.ball_points_from_poses(
            {int(b.index()): self.plant.EvalBodyPoseInWorld(context, b)
             for b in (self.platform, *self.upper)})

    def ball_points_from_poses(self, X_WB: dict[int, RigidTransform] | list[RigidTransform]
                               ) -> tuple[np.ndarray, np.ndarray]:
        """``ball_points`` from body poses.

        Args:
            X_WB: the bodies' poses indexed by body index (e.g. the plant's body-poses output
                port's value).

        Returns:
            (on the legs, on the platform), each (6, 3) (m).
        """
        X_WP = X_WB[int(self.platform.index())]
        on_legs = np.array([X_WB[int(b.index())].translation() for b in self.upper])
        on_platform = self.geometry.platform_points @ X_WP.rotation().matrix().T + \
            X_WP.translation()
        return on_legs, on_platform

    def loop_closure_gaps(self, context: Context,
                          X_WB: dict[int, RigidTransform] | list[RigidTransform] | None = None
                          ) -> np.ndarray:
        """The six loop-closure gaps |p_WBi(leg) - p_WBi(platform)|.

        Args:
            context: the plant's Context.
            X_WB: body poses by index to use instead of the Context's.

        Returns:
            The gaps (6,) (m).
        """
        on_legs, on_platform = (self.ball_points(context) if X_WB is None else
                                self.ball_points_from_poses(X_WB))
        return np.linalg.norm(on_legs - on_platform, axis=1)

    def assemble(self, context: Context, position: np.ndarray, quaternion: np.ndarray
                 ) -> None:
        """Sets every coordinate so that the chain is exactly closed at the pose, at rest.

        Args:
            context: the plant's Context.
            position: the platform's position p_WPo (3,) (m).
            quaternion: its orientation (4,), unit, w-x-y-z.

        Raises:
            ValueError: a leg would leave its stroke.
        """
        r = self.set_pose(context, position, quaternion)
        low, high = self.geometry.stroke_limits
        if np.any(r < low) or np.any(r > high):
            raise ValueError(f"the pose needs leg lengths {np.round(r, 4)} m, outside the stroke "
                             f"{self.geometry.stroke_limits} m")
        self.plant.SetVelocities(context, np.zeros(self.plant.num_velocities()))

    def set_pose(self, context: Context, position: np.ndarray, quaternion: np.ndarray
                 ) -> np.ndarray:
        """Sets the joint positions of the closed chain at the pose (velocities left alone).

        Args:
            context: the plant's Context.
            position: the platform's position (3,) (m).
            quaternion: its orientation (4,), unit, w-x-y-z.

        Returns:
            The leg lengths at the pose (6,) (m).
        """
        legs = leg_vectors(self.geometry, position, quaternion)
        r = np.linalg.norm(legs, axis=1)
        u_L = np.einsum("kji,kj->ki", self.R_BL, legs / r[:, None])
        # Universal joint: R_FM = Rx(θ1) Ry(θ2), so the leg axis z_M in F is
        # (sin θ2, -sin θ1 cos θ2, cos θ1 cos θ2).
        theta2 = np.arcsin(np.clip(u_L[:, 0], -1.0, 1.0))
        theta1 = np.arctan2(-u_L[:, 1], u_L[:, 2])
        q = self.plant.GetPositions(context)
        q[self.universal_position_indices[:, 0]] = theta1
        q[self.universal_position_indices[:, 1]] = theta2
        q[self.prismatic_position_indices()] = r - self.home_leg_lengths
        q[self.platform_position_indices] = np.concatenate([np.asarray(quaternion, float),
                                                            np.asarray(position, float)])
        self.plant.SetPositions(context, q)
        return r

    def set_default_pose(self, position: np.ndarray, quaternion: np.ndarray) -> None:
        """Makes the closed chain at the pose, at rest, the plant's default state.

        Every new Context then starts assembled.

        Args:
            position: the platform's position (3,) (m).
            quaternion: its orientation (4,), unit, w-x-y-z.

        Raises:
            ValueError: a leg would leave its stroke.
        """
        context = self.plant.CreateDefaultContext()
        self.assemble(context, position, quaternion)
        self.plant.SetDefaultPositions(self.plant.GetPositions(context))

    def loop_closure_gaps_from_positions(self, q: np.ndarray) -> np.ndarray:
        """``loop_closure_gaps`` from the plant's positions alone, compiled (for the loop).

        Args:
            q: the plant's positions.

        Returns:
            The gaps (6,) (m).
        """
        return loop_closure_gaps_from_positions(q, *self.gap_kernel_arguments())

    def gap_kernel_arguments(self) -> tuple[np.ndarray, ...]:
        """The fixed arguments of the compiled loop-gap kernel after q.

        A caller in the loop computes them once.

        Returns:
            (R_BL, base points, platform points, home leg lengths, universal, prismatic and
            platform position indices).
        """
        return (self.R_BL, self.geometry.base_points, self.geometry.platform_points,
                self.home_leg_lengths, self.universal_position_indices,
                self.prismatic_position_indices(), self.platform_position_indices)

    def constraint_jacobian(self, context: Context) -> np.ndarray:
        """The rate of the six loop-closure gaps p_WBi(leg) - p_WBi(platform).

        Args:
            context: the plant's Context.

        Returns:
            J_c (18, nv).
        """
        plant, world = self.plant, self.plant.world_frame()
        rows = []
        for i in range(6):
            J_leg = plant.CalcJacobianTranslationalVelocity(
                context, JacobianWrtVariable.kV, self.upper[i].body_frame(), np.zeros(3),
                world, world)
            J_plat = plant.CalcJacobianTranslationalVelocity(
                context, JacobianWrtVariable.kV, self.platform.body_frame(),
                self.geometry.platform_points[i], world, world)
            rows.append(J_leg - J_plat)
        return np.vstack(rows)

    def leg_velocity_basis(self, context: Context) -> np.ndarray:
        """The closed chain's velocity basis: every velocity is v = S r_dot.

        Args:
            context: the plant's Context.

        Returns:
            S (nv, 6) with J_c S = 0 and P S = I (P picks the prismatic velocities).
        """
        nv = self.plant.num_velocities()
        P = np.zeros((6, nv))
        P[np.arange(6), self.prismatic_velocity_indices()] = 1.0
        A = np.vstack([self.constraint_jacobian(context), P])
        rhs = np.zeros((nv, 6))
        rhs[-6:] = np.eye(6)
        return np.linalg.solve(A, rhs)

    def static_equilibrium_forces(self, context: Context) -> np.ndarray:
        """The leg forces that hold the platform still at the Context's pose under gravity.

        Args:
            context: the plant's Context.

        Returns:
            f = C(r) = -S' tau_g (6,) (N, positive extends the leg).
        """
        S = self.leg_velocity_basis(context)
        return -S.T @ self.plant.CalcGravityGeneralizedForces(context)


def add_gsp(builder: DiagramBuilder, geometry: GspGeometry | None = None, *,
            time_step: float = TIME_STEP, sdf_path: str | Path | None = None) -> GspPlant:
    """Adds a discrete (SAP) MultibodyPlant + SceneGraph holding the platform to ``builder``.

    The default geometry loads the shipped models/gough_stewart.sdf; any other geometry loads
    the SDF generated from it.

    Args:
        builder: the DiagramBuilder to add to.
        geometry: the platform (default: Table 1).
        time_step: the plant's period (s), positive.
        sdf_path: an SDF file to load instead of the geometry's.

    Returns:
        Handles to the finalized plant, its bodies and joints.

    Raises:
        ValueError: a non-positive ``time_step``, or a model without prismatic_1..6
            actuators and six ball constraints.
    """
    geometry = geometry or GspGeometry.default()
    if not (np.isfinite(time_step) and time_step > 0):
        raise ValueError(f"time_step must be positive: the ball constraints need a discrete "
                         f"plant, got {time_step}")
    config = MultibodyPlantConfig(time_step=time_step, discrete_contact_approximation="sap")
    plant, scene_graph = AddMultibodyPlant(config, builder)
    parser = Parser(plant)
    if sdf_path is None and geometry == GspGeometry.default():
        sdf_path = default_sdf_path()
    if sdf_path is not None:
        (instance,) = parser.AddModels(str(sdf_path))
    else:
        (instance,) = parser.AddModelsFromString(make_sdf(geometry), "sdf")
    plant.Finalize()
    handle = GspPlant(
        geometry=geometry, plant=plant, scene_graph=scene_graph, model_instance=instance,
        platform=plant.GetBodyByName("platform", instance),
        lower=[plant.GetBodyByName(f"lower_{k}", instance) for k in range(1, 7)],
        upper=[plant.GetBodyByName(f"upper_{k}", instance) for k in range(1, 7)],
        universal=[plant.GetJointByName(f"universal_{k}", instance) for k in range(1, 7)],
        prismatic=[plant.GetJointByName(f"prismatic_{k}", instance) for k in range(1, 7)],
    )
    actuated = [plant.get_joint_actuator(a).joint().name()
                for a in plant.GetJointActuatorIndices(instance)]
    if actuated != [f"prismatic_{k}" for k in range(1, 7)]:
        raise ValueError(f"the model's actuators must be prismatic_1..6 in order, got {actuated}")
    if plant.num_constraints() != 6:
        raise ValueError(f"the model must hold 6 ball constraints, got {plant.num_constraints()}")
    return handle


def make_plant(geometry: GspGeometry | None = None, *, time_step: float = TIME_STEP
               ) -> tuple[DiagramBuilder, GspPlant]:
    """A stand-alone plant, for analysis and tests.

    Args:
        geometry: the platform (default: Table 1).
        time_step: the plant's period (s).

    Returns:
        (the builder holding it, its ``GspPlant``).
    """
    builder = DiagramBuilder()
    return builder, add_gsp(builder, geometry, time_step=time_step)
