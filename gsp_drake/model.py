"""The Drake model of the platform: the SDFormat file generated from a ``GspGeometry``, the
discrete MultibodyPlant that loads it, assembly into a closed state, and what the plant says
about its legs.

Mechanism (per leg i): ``lower_i`` hangs on the base by the universal joint ``universal_i`` at
A_i; ``upper_i`` slides on it along the leg axis through the actuated prismatic joint
``prismatic_i``; ``upper_i``'s origin, the ball centre B_i, is held on the platform by a
``drake:ball_constraint``. Each leg frame L_i has +z along the leg from A_i to B_i; at the home
pose the universal angles and prismatic positions are all zero, so the leg length is
r_i = r_home_i + q_prismatic_i.
"""

import dataclasses
from pathlib import Path

import numpy as np
from pydrake.math import RollPitchYaw, RotationMatrix
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlantConfig
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.framework import DiagramBuilder

from gsp_drake.geometry import MODELS_DIR, GspGeometry

DEFAULT_SDF = MODELS_DIR / "gough_stewart.sdf"
MODEL_NAME = "gough_stewart"
TIME_STEP = 1e-3


def leg_frame_rotations(geometry):
    """R_BL_i (6, 3, 3): z along the home leg direction, x horizontal where possible."""
    legs = geometry.home_position + geometry.platform_points - geometry.base_points
    rotations = []
    for leg in legs:
        z = leg / np.linalg.norm(leg)
        helper = np.array([0.0, 0.0, 1.0]) if abs(z[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
        x = np.cross(helper, z)
        x /= np.linalg.norm(x)
        rotations.append(np.column_stack([x, np.cross(z, x), z]))
    return np.array(rotations)


def _num(x):
    return repr(float(x))


def _fmt(values):
    return " ".join(repr(float(v)) for v in np.ravel(values))


def _pose(p, R=None):
    rpy = RollPitchYaw(RotationMatrix(np.eye(3) if R is None else R)).vector()
    return f"<pose>{_fmt(p)} {_fmt(rpy)}</pose>"


def _inertial(mass, inertia, com):
    ixx, iyy, izz = inertia
    return (f"<inertial>{_pose(com)}<mass>{_num(mass)}</mass><inertia><ixx>{_num(ixx)}</ixx>"
            f"<iyy>{_num(iyy)}</iyy><izz>{_num(izz)}</izz><ixy>0</ixy><ixz>0</ixz><iyz>0</iyz>"
            f"</inertia></inertial>")


def _cylinder(name, radius, length, z_centre, rgba):
    return (f'<visual name="{name}">{_pose([0, 0, z_centre])}<geometry><cylinder>'
            f"<radius>{_num(radius)}</radius><length>{_num(length)}</length></cylinder></geometry>"
            f"<material><diffuse>{rgba}</diffuse></material></visual>")


def make_sdf(geometry):
    """The SDFormat text of ``geometry``'s closed-chain model (deterministic)."""
    g = geometry
    R_BL = leg_frame_rotations(g)
    r_home = g.home_leg_lengths
    p_BoBi_home = g.home_position + g.platform_points
    low, high = g.stroke_limits
    m, c, L = g.leg_section_mass, g.leg_section_com_offset, g.leg_section_length
    base_radius = 1.05 * np.max(np.linalg.norm(g.base_points[:, :2], axis=1))
    platform_radius = 1.1 * np.max(np.linalg.norm(g.platform_points[:, :2], axis=1))
    lines = [
        '<?xml version="1.0"?>',
        "<!-- Generated from the geometry by gsp_drake.model.make_sdf (gsp-drake "
        "generate-model); edit the geometry YAML, not this file. -->",
        '<sdf version="1.9" xmlns:drake="http://drake.mit.edu">',
        f'<model name="{MODEL_NAME}">',
        '<link name="base">',
        _inertial(1.0, [1.0, 1.0, 1.0], [0, 0, 0]),
        _cylinder("base_disc", base_radius, 0.02, -0.01, "0.4 0.4 0.45 1"),
        "</link>",
        '<joint name="base_weld" type="fixed"><parent>world</parent><child>base</child></joint>',
        '<link name="platform">',
        _pose(g.home_position),
        _inertial(g.platform_mass, g.platform_inertia, [0, 0, 0]),
        _cylinder("platform_disc", platform_radius, 0.02, 0.0, "0.2 0.5 0.8 1"),
        "</link>",
    ]
    for i in range(6):
        k = i + 1
        lines += [
            f'<link name="lower_{k}">',
            _pose(g.base_points[i], R_BL[i]),
            _inertial(m, g.leg_section_inertia, [0, 0, c]),
            _cylinder(f"lower_{k}_tube", 0.025, L, 0.5 * L, "0.7 0.7 0.7 1"),
            "</link>",
            f'<link name="upper_{k}">',
            _pose(p_BoBi_home[i], R_BL[i]),
            _inertial(m, g.leg_section_inertia, [0, 0, -c]),
            _cylinder(f"upper_{k}_rod", 0.015, L, -0.5 * L, "0.9 0.6 0.1 1"),
            "</link>",
            f'<joint name="universal_{k}" type="universal">',
            "<parent>base</parent>",
            f"<child>lower_{k}</child>",
            "<axis><xyz>1 0 0</xyz><limit><effort>0</effort></limit></axis>",
            "<axis2><xyz>0 1 0</xyz><limit><effort>0</effort></limit></axis2>",
            "</joint>",
            f'<joint name="prismatic_{k}" type="prismatic">',
            f"<parent>lower_{k}</parent>",
            f"<child>upper_{k}</child>",
            "<axis><xyz>0 0 1</xyz><limit>"
            f"<lower>{_num(low - r_home[i])}</lower><upper>{_num(high - r_home[i])}</upper>"
            f"<effort>{_num(g.max_leg_force)}</effort></limit></axis>",
            "</joint>",
            "<drake:ball_constraint>",
            f"<drake:ball_constraint_body_A>upper_{k}</drake:ball_constraint_body_A>",
            "<drake:ball_constraint_body_B>platform</drake:ball_constraint_body_B>",
            "<drake:ball_constraint_p_AP>0 0 0</drake:ball_constraint_p_AP>",
            f"<drake:ball_constraint_p_BQ>{_fmt(g.platform_points[i])}"
            "</drake:ball_constraint_p_BQ>",
            "</drake:ball_constraint>",
        ]
    lines += ["</model>", "</sdf>", ""]
    return "\n".join(lines)


def write_sdf(geometry, path):
    Path(path).write_text(make_sdf(geometry))
    return Path(path)


@dataclasses.dataclass
class GspPlant:
    """Handles into a finalized plant holding one platform model."""

    geometry: GspGeometry
    plant: object
    scene_graph: object
    model_instance: object
    platform: object
    lower: list
    upper: list
    universal: list
    prismatic: list

    def __post_init__(self):
        self._R_BL = leg_frame_rotations(self.geometry)
        self._universal_positions = np.array([[j.position_start(), j.position_start() + 1]
                                              for j in self.universal])
        start = self.platform.floating_positions_start()
        self._platform_positions = np.arange(start, start + 7)

    @property
    def home_leg_lengths(self):
        return self.geometry.home_leg_lengths

    def prismatic_position_indices(self):
        return np.array([j.position_start() for j in self.prismatic])

    def prismatic_velocity_indices(self):
        return np.array([j.velocity_start() for j in self.prismatic])

    def leg_lengths(self, context):
        """r_i = r_home_i + q_prismatic_i, from the plant's state."""
        q = self.plant.GetPositions(context)
        return self.home_leg_lengths + q[self.prismatic_position_indices()]

    def leg_velocities(self, context):
        return self.plant.GetVelocities(context)[self.prismatic_velocity_indices()]

    def platform_pose(self, context):
        """(p_WPo_W, quaternion of R_WP) from the plant."""
        X_WP = self.plant.EvalBodyPoseInWorld(context, self.platform)
        q = X_WP.rotation().ToQuaternion().wxyz()
        return X_WP.translation().copy(), q * (1.0 if q[0] >= 0 else -1.0)

    def ball_points(self, context):
        """p_WBi (6, 3) as carried by the legs (upper_i origins) and by the platform."""
        return self.ball_points_from_poses(
            {int(b.index()): self.plant.EvalBodyPoseInWorld(context, b)
             for b in (self.platform, *self.upper)})

    def ball_points_from_poses(self, X_WB):
        """``ball_points`` from body poses indexed by body index (e.g. the plant's body-poses
        output port)."""
        X_WP = X_WB[int(self.platform.index())]
        on_legs = np.array([X_WB[int(b.index())].translation() for b in self.upper])
        on_platform = self.geometry.platform_points @ X_WP.rotation().matrix().T + \
            X_WP.translation()
        return on_legs, on_platform

    def loop_closure_gaps(self, context, X_WB=None):
        """|p_WBi(leg) - p_WBi(platform)| (6,), m; from ``X_WB`` (body poses by index) if given."""
        on_legs, on_platform = (self.ball_points(context) if X_WB is None else
                                self.ball_points_from_poses(X_WB))
        return np.linalg.norm(on_legs - on_platform, axis=1)

    def assemble(self, context, position, quaternion):
        """Sets every coordinate so that the chain is exactly closed at the platform pose, at
        rest. Raises ValueError if a leg would leave its stroke."""
        r = self.set_pose(context, position, quaternion)
        low, high = self.geometry.stroke_limits
        if np.any(r < low) or np.any(r > high):
            raise ValueError(f"the pose needs leg lengths {np.round(r, 4)} m, outside the stroke "
                             f"{self.geometry.stroke_limits} m")
        self.plant.SetVelocities(context, np.zeros(self.plant.num_velocities()))

    def set_pose(self, context, position, quaternion):
        """Sets the joint positions of the closed chain at the platform pose (velocities are
        left alone); returns the leg lengths."""
        from gsp_drake.kinematics import leg_vectors

        legs = leg_vectors(self.geometry, position, quaternion)
        r = np.linalg.norm(legs, axis=1)
        u_L = np.einsum("kji,kj->ki", self._R_BL, legs / r[:, None])
        # Universal joint: R_FM = Rx(θ1) Ry(θ2), so the leg axis z_M in F is
        # (sin θ2, -sin θ1 cos θ2, cos θ1 cos θ2).
        theta2 = np.arcsin(np.clip(u_L[:, 0], -1.0, 1.0))
        theta1 = np.arctan2(-u_L[:, 1], u_L[:, 2])
        q = self.plant.GetPositions(context)
        q[self._universal_positions[:, 0]] = theta1
        q[self._universal_positions[:, 1]] = theta2
        q[self.prismatic_position_indices()] = r - self.home_leg_lengths
        q[self._platform_positions] = np.concatenate([np.asarray(quaternion, float),
                                                      np.asarray(position, float)])
        self.plant.SetPositions(context, q)
        return r

    def constraint_jacobian(self, context):
        """J_c (18, nv): the rate of the six loop-closure gaps p_WBi(leg) - p_WBi(platform)."""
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

    def leg_velocity_basis(self, context):
        """S (nv, 6): every closed-chain velocity is v = S r_dot (J_c S = 0, P S = I)."""
        nv = self.plant.num_velocities()
        P = np.zeros((6, nv))
        P[np.arange(6), self.prismatic_velocity_indices()] = 1.0
        A = np.vstack([self.constraint_jacobian(context), P])
        rhs = np.zeros((nv, 6))
        rhs[-6:] = np.eye(6)
        return np.linalg.solve(A, rhs)

    def static_equilibrium_forces(self, context):
        """Leg forces f (6,) that hold the platform still at the context's pose under gravity:
        C(r) = -S' tau_g (positive force extends the leg)."""
        S = self.leg_velocity_basis(context)
        return -S.T @ self.plant.CalcGravityGeneralizedForces(context)


def add_gsp(builder, geometry=None, time_step=TIME_STEP, sdf_path=None):
    """Adds a discrete (SAP) MultibodyPlant + SceneGraph holding the platform to ``builder``.

    The default geometry loads models/gough_stewart.sdf; any other geometry loads the SDF
    generated from it (``sdf_path`` to load a given file instead). Returns a ``GspPlant``.
    """
    geometry = geometry or GspGeometry.default()
    config = MultibodyPlantConfig(time_step=time_step, discrete_contact_approximation="sap")
    plant, scene_graph = AddMultibodyPlant(config, builder)
    parser = Parser(plant)
    if sdf_path is None and geometry == GspGeometry.default() and DEFAULT_SDF.exists():
        sdf_path = DEFAULT_SDF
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


def make_plant(geometry=None, time_step=TIME_STEP):
    """A stand-alone (builder, GspPlant) pair, for analysis and tests."""
    builder = DiagramBuilder()
    return builder, add_gsp(builder, geometry, time_step)
