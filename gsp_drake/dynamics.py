"""The leg-space dynamics model A(r) r̈ + B(r, ṙ) ṙ + C(r) = f + τ (paper Sec. 2), derived
from a control-model MultibodyPlant of the same SDF.

The closed chain has the six leg lengths as independent coordinates: every velocity is
v = S ṙ with J_c S = 0 (the ball constraints) and P S = I (P picks the prismatic velocities),
and every acceleration is v̇ = S r̈ + w with J_c w = -J̇_c v, P w = 0. Projecting
M v̇ + C(q, v) v = τ_g + B_u f + J_cᵀ λ onto S (Sᵀ J_cᵀ = 0, Sᵀ B_u = I) gives

    A = Sᵀ M S,   B ṙ = Sᵀ (M w + C(q, v) v),   C = -Sᵀ τ_g.
"""

import dataclasses

import numpy as np
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.framework import DiagramBuilder

from gsp_drake.model import add_gsp


@dataclasses.dataclass
class LegSpaceTerms:
    A: np.ndarray  # (6, 6) inertia
    B_rdot: np.ndarray  # (6,) Coriolis/centrifugal term B(r, ṙ) ṙ
    C: np.ndarray  # (6,) gravity term (the static-equilibrium forces)


class LegSpaceDynamics:
    """A, Bṙ, C at a platform pose and leg velocities, for the platform ``geometry`` (whose
    masses and inertias are the model's parameters)."""

    def __init__(self, geometry):
        self.geometry = geometry
        builder = DiagramBuilder()
        self.gsp = add_gsp(builder, geometry)
        self._diagram = builder.Build()
        self._root = self._diagram.CreateDefaultContext()
        self.context = self.gsp.plant.GetMyMutableContextFromRoot(self._root)
        plant = self.gsp.plant
        nv = plant.num_velocities()
        self._P = np.zeros((6, nv))
        self._P[np.arange(6), self.gsp.prismatic_velocity_indices()] = 1.0
        self._rhs = np.zeros((nv, 7))
        self._rhs[18:, :6] = np.eye(6)

    def evaluate(self, position, quaternion, r_dot):
        gsp, plant, context = self.gsp, self.gsp.plant, self.context
        gsp.set_pose(context, position, quaternion)
        world = plant.world_frame()
        J_c = gsp.constraint_jacobian(context)
        S = np.linalg.solve(np.vstack([J_c, self._P]), self._rhs[:, :6])
        v = S @ np.asarray(r_dot, dtype=float)
        plant.SetVelocities(context, v)
        bias = np.empty(18)
        p_PoBi_P = gsp.geometry.platform_points.T
        on_platform = plant.CalcBiasTranslationalAcceleration(
            context, JacobianWrtVariable.kV, gsp.platform.body_frame(), p_PoBi_P, world, world)
        for i, body in enumerate(gsp.upper):
            on_leg = plant.CalcBiasTranslationalAcceleration(
                context, JacobianWrtVariable.kV, body.body_frame(), np.zeros(3), world, world)
            bias[3 * i:3 * i + 3] = on_leg[:, 0] - on_platform[:, i]
        rhs = np.zeros(plant.num_velocities())
        rhs[:18] = -bias
        w = np.linalg.solve(np.vstack([J_c, self._P]), rhs)
        M = plant.CalcMassMatrix(context)
        Cv = plant.CalcBiasTerm(context)
        tau_g = plant.CalcGravityGeneralizedForces(context)
        return LegSpaceTerms(A=S.T @ M @ S, B_rdot=S.T @ (M @ w + Cv), C=-S.T @ tau_g)
