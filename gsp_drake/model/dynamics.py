"""The leg-space dynamics model A(r) r̈ + B(r, ṙ) ṙ + C(r) = f + τ (paper Sec. 2),
derived from a control-model MultibodyPlant of the same SDF.

The closed chain has the six leg lengths as independent coordinates: every velocity is
v = S ṙ with J_c S = 0 (the ball constraints) and P S = I (P picks the prismatic velocities),
and every acceleration is v̇ = S r̈ + w with J_c w = -J̇_c v, P w = 0. Projecting
M v̇ + C(q, v) v = τ_g + B_u f + J_cᵀ λ onto S (Sᵀ J_cᵀ = 0, Sᵀ B_u = I) gives

    A = Sᵀ M S,   B ṙ = Sᵀ (M w + C(q, v) v),   C = -Sᵀ τ_g.
"""

import dataclasses
import math

import numpy as np
from numba import njit
from pydrake.systems.framework import DiagramBuilder

from gsp_drake.model.plant import add_gsp


@njit(cache=True)
def solve_small(A, b):
    """np.linalg.solve, compiled: for the few small systems solved every control step, where
    numpy's wrapper costs more than the solve."""
    return np.linalg.solve(A, b)


@njit(cache=True)
def _cross(a, b):
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                     a[0] * b[1] - a[1] * b[0]])


@njit(cache=True)
def _jacobian_kernel(p, quat, R_BF, base, platform, universal_v, prismatic_v, omega0, vel0, J):
    """Fills J (18, nv) = d/dv [ball point on leg i - ball point on the platform]; returns the
    leg kinematics (u, r, x_F, y_M, p_PoBi_W) the bias needs.

    Leg i: a_i + r_i u_i, with ω_L = θ̇1 x_F + θ̇2 y_M (y_M = R_BF Rx(θ1) e_y), so the columns
    are r (x_F x u), r (y_M x u) and u. Platform: p + R b_i, columns -[R b_i]x (ω) and I (v).
    """
    w, x, y, z = quat[0], quat[1], quat[2], quat[3]
    R = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                  [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                  [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])
    u = np.empty((6, 3))
    r = np.empty(6)
    theta = np.empty((6, 2))
    x_F = np.empty((6, 3))
    y_M = np.empty((6, 3))
    pb = np.empty((6, 3))
    for i in range(6):
        pb[i] = R @ platform[i]
        leg = p + pb[i] - base[i]
        r[i] = math.sqrt(leg @ leg)
        u[i] = leg / r[i]
        u_F = R_BF[i].T @ u[i]
        theta1 = math.atan2(-u_F[1], u_F[2])
        theta[i, 0] = theta1
        theta[i, 1] = math.asin(min(1.0, max(-1.0, u_F[0])))
        x_F[i] = R_BF[i][:, 0]
        y_M[i] = R_BF[i][:, 1] * math.cos(theta1) + R_BF[i][:, 2] * math.sin(theta1)
        c1 = r[i] * _cross(x_F[i], u[i])
        c2 = r[i] * _cross(y_M[i], u[i])
        for a in range(3):
            row = 3 * i + a
            J[row, universal_v[i, 0]] = c1[a]
            J[row, universal_v[i, 1]] = c2[a]
            J[row, prismatic_v[i]] = u[i, a]
            J[row, vel0 + a] = -1.0
        px, py, pz = pb[i, 0], pb[i, 1], pb[i, 2]
        J[3 * i, omega0 + 1], J[3 * i, omega0 + 2] = -pz, py
        J[3 * i + 1, omega0], J[3 * i + 1, omega0 + 2] = pz, -px
        J[3 * i + 2, omega0], J[3 * i + 2, omega0 + 1] = -py, px
    return u, r, x_F, y_M, pb, theta


@njit(cache=True)
def _bias_kernel(v, r_dot, u, r, x_F, y_M, pb, universal_v, omega0):
    """J̇_c v (18,), the gap accelerations at v̇ = 0: on leg i 2 ṙ (ω_L x u) + r (ω̇_L x u)
    + r ω_L x (ω_L x u) with ω̇_L = θ̇1 θ̇2 (x_F x y_M); on the platform ω_P x (ω_P x R b_i)."""
    out = np.empty(18)
    w_P = v[omega0:omega0 + 3]
    for i in range(6):
        t1, t2 = v[universal_v[i, 0]], v[universal_v[i, 1]]
        omega = t1 * x_F[i] + t2 * y_M[i]
        omega_dot = t1 * t2 * _cross(x_F[i], y_M[i])
        w_u = _cross(omega, u[i])
        leg = 2.0 * r_dot[i] * w_u + r[i] * _cross(omega_dot, u[i]) + r[i] * _cross(omega, w_u)
        plat = _cross(w_P, _cross(w_P, pb[i]))
        out[3 * i:3 * i + 3] = leg - plat
    return out


@dataclasses.dataclass
class LegSpaceTerms:
    """The nominal model at one state, as the controllers use it (A0, B0 ṙ, C0)."""

    A: np.ndarray  # (6, 6) inertia
    B_rdot: np.ndarray  # (6,) Coriolis/centrifugal term B(r, ṙ) ṙ
    C: np.ndarray  # (6,) gravity term (the static-equilibrium forces)


class LegSpaceDynamics:
    """A, Bṙ, C at a platform pose and leg velocities, for the platform ``geometry`` (whose
    masses and inertias are the model's parameters).

    M, C(q, v) v and τ_g come from the control-model plant; the constraint Jacobian J_c and the
    bias J̇_c v are written out from the leg kinematics (ball point a_i + r_i u_i on the leg,
    p + R b_i on the platform) in compiled kernels instead of a dozen plant queries
    (``GspPlant.constraint_jacobian`` is the plant's own, and a test checks they agree).
    """

    def __init__(self, geometry):
        self.geometry = geometry
        builder = DiagramBuilder()
        self.gsp = add_gsp(builder, geometry)
        self._diagram = builder.Build()
        self._root = self._diagram.CreateDefaultContext()
        self.context = self.gsp.plant.GetMyMutableContextFromRoot(self._root)
        plant, gsp = self.gsp.plant, self.gsp
        nv = plant.num_velocities()
        self.nv = nv
        self._prismatic_v = gsp.prismatic_velocity_indices()
        self._universal_v = gsp.universal_velocity_indices
        start = gsp.platform.floating_velocities_start_in_v()
        self._omega_v = np.arange(start, start + 3)  # w_WP_W, then v_WPo_W
        self._vel_v = np.arange(start + 3, start + 6)
        # [J_c; P]: v = S ṙ solves [J_c; P] v = [0; ṙ] (rows 0..17 are refilled at each pose).
        self._JcP = np.zeros((nv, nv))
        self._JcP[18 + np.arange(6), self._prismatic_v] = 1.0
        self._rhs = np.zeros((nv, 7))
        self._rhs[18:, :6] = np.eye(6)
        self._q = plant.GetPositions(self.context).copy()
        self._universal_q = gsp.universal_position_indices
        self._prismatic_q = gsp.prismatic_position_indices()
        self._platform_q = gsp.platform_position_indices
        self._r_home = gsp.home_leg_lengths
        self._R_BF = np.ascontiguousarray(gsp.R_BL)  # universal frame F = home leg frame

    def constraint_jacobian(self, position, quaternion):
        """J_c (18, nv) at the pose, written out (see the class docstring)."""
        J = np.zeros((18, self.nv))
        _jacobian_kernel(np.asarray(position, float), np.asarray(quaternion, float),
                         self._R_BF, self.geometry.base_points, self.geometry.platform_points,
                         self._universal_v, self._prismatic_v, self._omega_v[0],
                         self._vel_v[0], J)
        return J

    def evaluate(self, position, quaternion, r_dot):
        plant, context = self.gsp.plant, self.context
        r_dot = np.asarray(r_dot, dtype=float)
        position = np.asarray(position, dtype=float)
        quaternion = np.asarray(quaternion, dtype=float)
        u, r, x_F, y_M, pb, theta = _jacobian_kernel(
            position, quaternion, self._R_BF, self.geometry.base_points,
            self.geometry.platform_points, self._universal_v, self._prismatic_v,
            self._omega_v[0], self._vel_v[0], self._JcP[:18])
        # v = S ṙ solves [J_c; P] v = [0; ṙ]; then S and w in one solve with seven columns.
        rhs_v = np.zeros(self.nv)
        rhs_v[18:] = r_dot
        v = solve_small(self._JcP, rhs_v)
        self._rhs[:18, 6] = -_bias_kernel(v, r_dot, u, r, x_F, y_M, pb, self._universal_v,
                                          self._omega_v[0])
        Sw = solve_small(self._JcP, self._rhs)
        S, w = Sw[:, :6], Sw[:, 6]
        q = self._q
        q[self._universal_q[:, 0]] = theta[:, 0]
        q[self._universal_q[:, 1]] = theta[:, 1]
        q[self._prismatic_q] = r - self._r_home
        q[self._platform_q[:4]] = quaternion
        q[self._platform_q[4:]] = position
        plant.SetPositions(context, q)
        plant.SetVelocities(context, v)
        mass_matrix = plant.CalcMassMatrix(context)
        Cv = plant.CalcBiasTerm(context)
        tau_g = plant.CalcGravityGeneralizedForces(context)
        ST = S.T
        return LegSpaceTerms(A=ST @ mass_matrix @ S, B_rdot=ST @ (mass_matrix @ w + Cv),
                             C=-ST @ tau_g)
