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
from typing import Any

import numpy as np
from numba import njit
from numpy.typing import ArrayLike
from pydrake.systems.framework import DiagramBuilder

from gsp_drake.geometry import GspGeometry
from gsp_drake.jacobian import leg_jacobian_rows
from gsp_drake.kinematics.rotations import rotation_matrix_of
from gsp_drake.model.plant import add_gsp
from gsp_drake.small_matrices import dot3, invert_into, matrix_vector_into


@njit(cache=True)
def solve_small(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """np.linalg.solve, compiled: for the few small systems solved every control step, where
    numpy's wrapper costs more than the solve."""
    return np.linalg.solve(A, b)


@njit(cache=True)
def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                     a[0] * b[1] - a[1] * b[0]])


@njit(cache=True)
def _jacobian_kernel(p: np.ndarray, quat: np.ndarray, R_BF: np.ndarray, base: np.ndarray,
                     platform: np.ndarray, universal_v: np.ndarray, prismatic_v: np.ndarray,
                     omega0: int, vel0: int, J: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Fills J (18, nv) = d/dv [ball point on leg i - ball point on the platform]; returns the
    leg kinematics the bias needs (u, r, x_F, y_M, p_PoBi_W) and the universal angles θ
    (6, 2) that pose the plant.

    Leg i: a_i + r_i u_i, with ω_L = θ̇1 x_F + θ̇2 y_M (y_M = R_BF Rx(θ1) e_y), so the columns
    are r (x_F x u), r (y_M x u) and u. Platform: p + R b_i, columns -[R b_i]x (ω) and I (v).
    """
    R = rotation_matrix_of(quat[0], quat[1], quat[2], quat[3])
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
def _bias_kernel(v: np.ndarray, r_dot: np.ndarray, u: np.ndarray, r: np.ndarray, x_F: np.ndarray,
                 y_M: np.ndarray, pb: np.ndarray, universal_v: np.ndarray, omega0: int
                ) -> np.ndarray:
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
    """The nominal model at one state, as the controllers use it (A0, B0 ṙ, C0).

    Attributes:
        A: (6, 6) the leg-space inertia A0 (kg).
        B_rdot: (6,) the Coriolis/centrifugal term B0(r, ṙ) ṙ (N).
        C: (6,) the gravity term C0 (N): the static-equilibrium forces.
        buffer: (8, 6) rows A, B ṙ, C when the three are views of one array, else None.
    """

    A: np.ndarray  # (6, 6) inertia
    B_rdot: np.ndarray  # (6,) Coriolis/centrifugal term B(r, ṙ) ṙ
    C: np.ndarray  # (6,) gravity term (the static-equilibrium forces)
    buffer: np.ndarray | None = None  # (8, 6) rows A, B ṙ, C when the three share one array

    def __deepcopy__(self, memo: dict[int, Any]) -> "LegSpaceTerms":
        # Drake clones a port's value per cache entry: keep the three as views of one buffer.
        if self.buffer is None:
            return LegSpaceTerms(A=self.A.copy(), B_rdot=self.B_rdot.copy(), C=self.C.copy())
        buffer = self.buffer.copy()
        return LegSpaceTerms(A=buffer[:6], B_rdot=buffer[6], C=buffer[7], buffer=buffer)


class LegSpaceDynamics:
    """A, Bṙ, C at a platform pose and leg velocities, for the platform ``geometry`` (whose
    masses and inertias are the model's parameters).

    M, C(q, v) v and τ_g come from the control-model plant; the constraint Jacobian J_c and the
    bias J̇_c v are written out from the leg kinematics (ball point a_i + r_i u_i on the leg,
    p + R b_i on the platform) in compiled kernels instead of a dozen plant queries
    (``GspPlant.constraint_jacobian`` is the plant's own, and a test checks they agree).

    Args:
        geometry: the platform whose masses and inertias are the model's.
    """

    def __init__(self, geometry: GspGeometry) -> None:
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

    def constraint_jacobian(self, position: ArrayLike, quaternion: ArrayLike) -> np.ndarray:
        """The constraint Jacobian at a pose, written out (see the class docstring).

        Args:
            position: the platform's position (3,) (m).
            quaternion: its orientation (4,), unit, w-x-y-z.

        Returns:
            J_c (18, nv).
        """
        J = np.zeros((18, self.nv))
        _jacobian_kernel(np.asarray(position, float), np.asarray(quaternion, float),
                         self._R_BF, self.geometry.base_points, self.geometry.platform_points,
                         self._universal_v, self._prismatic_v, self._omega_v[0],
                         self._vel_v[0], J)
        return J

    def evaluate(self, position: ArrayLike, quaternion: ArrayLike, r_dot: ArrayLike
                 ) -> LegSpaceTerms:
        """The model's terms at a platform pose and leg velocities.

        Args:
            position: the platform's position (3,) (m).
            quaternion: its orientation (4,), unit, w-x-y-z.
            r_dot: the leg velocities (6,) (m/s).

        Returns:
            A, B ṙ and C.
        """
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


@njit(cache=True)
def _add_gram(A: np.ndarray, M: np.ndarray, weight: float) -> None:
    """A += weight Mᵀ M for M (3, 6)."""
    for j in range(6):
        for k in range(j, 6):
            acc = M[0, j] * M[0, k] + M[1, j] * M[1, k] + M[2, j] * M[2, k]
            A[j, k] += weight * acc
            if k != j:
                A[k, j] += weight * acc


@njit(cache=True)
def _add_transpose_times(out: np.ndarray, M: np.ndarray, vector: np.ndarray, weight: float) -> None:
    """out += weight Mᵀ vector for M (3, 6)."""
    for j in range(6):
        out[j] += weight * (M[0, j] * vector[0] + M[1, j] * vector[1] + M[2, j] * vector[2])


@njit(cache=True)
def leg_space_kernel(p: np.ndarray, quat: np.ndarray, r_dot: np.ndarray, base: np.ndarray,
                     platform: np.ndarray, platform_inertia: np.ndarray, platform_mass: float,
                     section_mass: float, section_com_offset: float, section_inertia: float,
                     gravity: np.ndarray, out: np.ndarray) -> None:
    """A (6, 6), B ṙ (6,) and C (6,) of slender legs in closed form, written to out (8, 6):
    rows 0..5 A, 6 B ṙ, 7 C.

    Platform: twist [v; ω] = J⁻¹ ṙ (J the leg Jacobian of ``gsp_drake.jacobian``, rows
    [u_iᵀ, (ρ_i × u_i)ᵀ], ρ_i = R b_i).
    Leg i: u̇_i = (I - u uᵀ)(v + ω × ρ_i) / r_i = U_i ṙ; the lower section's centre of mass
    moves at c u̇_i, the upper's at ṙ_i u_i + (r_i - c) u̇_i, both turn at ω⊥ = u_i × u̇_i (a
    slender section has no inertia about its axis, so its spin does not count). The biases are
    the bodies' accelerations at r̈ = 0: J [a; α] = -q with q_i = u̇_i·v_Bi + u_i·(ω × (ω × ρ_i)),
    ü_i = (a_Bi - 2 ṙ_i u̇_i) / r_i. Then A = Σ J_bᵀ M_b J_b, B ṙ = Σ J_bᵀ (M_b a_b + ω × I ω)
    and C = -Σ J_bᵀ m_b g over the platform and the twelve sections.
    """
    R = rotation_matrix_of(quat[0], quat[1], quat[2], quat[3])
    rho = np.empty((6, 3))
    for i in range(6):
        for k in range(3):
            rho[i, k] = R[k, 0] * platform[i, 0] + R[k, 1] * platform[i, 1] + \
                R[k, 2] * platform[i, 2]
    r = np.empty(6)
    J = np.empty((6, 6))
    leg_jacobian_rows(p, rho, base, J, r)
    u = np.ascontiguousarray(J[:, :3])
    Jinv = np.empty((6, 6))
    if not invert_into(J, Jinv):
        raise ValueError("leg_space_kernel: the leg Jacobian is singular at this pose")
    twist = np.zeros(6)
    for j in range(6):
        for k in range(6):
            twist[j] += Jinv[j, k] * r_dot[k]
    v, om = twist[:3], twist[3:]
    # I_W = R diag(I_p) Rᵀ
    I_W = np.empty((3, 3))
    for j in range(3):
        for k in range(3):
            I_W[j, k] = R[j, 0] * platform_inertia[0] * R[k, 0] + \
                R[j, 1] * platform_inertia[1] * R[k, 1] + R[j, 2] * platform_inertia[2] * R[k, 2]
    Jv = np.ascontiguousarray(Jinv[:3])
    Jw = np.ascontiguousarray(Jinv[3:])
    A = np.zeros((6, 6))
    _add_gram(A, Jv, platform_mass)
    IJw = np.zeros((3, 6))
    for j in range(3):
        for k in range(6):
            IJw[j, k] = I_W[j, 0] * Jw[0, k] + I_W[j, 1] * Jw[1, k] + I_W[j, 2] * Jw[2, k]
    for j in range(6):
        for k in range(6):
            A[j, k] += Jw[0, j] * IJw[0, k] + Jw[1, j] * IJw[1, k] + Jw[2, j] * IJw[2, k]
    U = np.empty((6, 3, 6))
    u_dot = np.empty((6, 3))
    q = np.empty(6)
    EJ = np.empty((3, 6))
    for i in range(6):
        ui, ri = u[i], rho[i]
        # E Jinv = Jv - [ρ]x Jw, then (I - u uᵀ) / r
        for k in range(6):
            EJ[0, k] = Jv[0, k] - (ri[1] * Jw[2, k] - ri[2] * Jw[1, k])
            EJ[1, k] = Jv[1, k] - (ri[2] * Jw[0, k] - ri[0] * Jw[2, k])
            EJ[2, k] = Jv[2, k] - (ri[0] * Jw[1, k] - ri[1] * Jw[0, k])
            dot = ui[0] * EJ[0, k] + ui[1] * EJ[1, k] + ui[2] * EJ[2, k]
            for d in range(3):
                U[i, d, k] = (EJ[d, k] - ui[d] * dot) / r[i]
        for d in range(3):
            acc = 0.0
            for k in range(6):
                acc += U[i, d, k] * r_dot[k]
            u_dot[i, d] = acc
        v_B = v + _cross(om, ri)
        q[i] = dot3(u_dot[i], v_B) + dot3(ui, _cross(om, _cross(om, ri)))
    acc6 = np.zeros(6)
    for j in range(6):
        for k in range(6):
            acc6[j] -= Jinv[j, k] * q[k]
    a, alpha = acc6[:3], acc6[3:]
    B = np.zeros(6)
    C = np.zeros(6)
    _add_transpose_times(B, Jv, a, platform_mass)
    I_alpha = np.empty(3)
    I_om = np.empty(3)
    matrix_vector_into(I_W, alpha, I_alpha)
    matrix_vector_into(I_W, om, I_om)
    _add_transpose_times(B, Jw, I_alpha + _cross(om, I_om), 1.0)
    _add_transpose_times(C, Jv, gravity, -platform_mass)
    m, c, I_s = section_mass, section_com_offset, section_inertia
    W = np.empty((3, 6))
    Om = np.empty((3, 6))
    for i in range(6):
        ui = u[i]
        for d in range(3):
            for k in range(6):
                W[d, k] = (r[i] - c) * U[i, d, k]
            W[d, i] += ui[d]
        for k in range(6):
            Om[0, k] = ui[1] * U[i, 2, k] - ui[2] * U[i, 1, k]
            Om[1, k] = ui[2] * U[i, 0, k] - ui[0] * U[i, 2, k]
            Om[2, k] = ui[0] * U[i, 1, k] - ui[1] * U[i, 0, k]
        Ui = U[i]
        _add_gram(A, Ui, m * c * c)
        _add_gram(A, W, m)
        _add_gram(A, Om, 2.0 * I_s)
        a_B = a + _cross(alpha, rho[i]) + _cross(om, _cross(om, rho[i]))
        u_ddot = (a_B - 2.0 * r_dot[i] * u_dot[i]) / r[i]
        _add_transpose_times(B, Ui, u_ddot, m * c * c)
        _add_transpose_times(B, W, 2.0 * r_dot[i] * u_dot[i] + (r[i] - c) * u_ddot, m)
        _add_transpose_times(B, Om, _cross(ui, u_ddot), 2.0 * I_s)
        _add_transpose_times(C, Ui, gravity, -m * c)
        _add_transpose_times(C, W, gravity, -m)
    out[:6] = A
    out[6] = B
    out[7] = C


class CompiledLegSpaceModel:
    """The same A, B ṙ, C as ``LegSpaceDynamics`` in closed form, compiled
    (``leg_space_kernel``): a few µs a call instead of the control plant's queries. It needs
    slender leg sections (inertia diag(I, I, 0) about the centre of mass in the leg frame, as
    Table 1's); ``make_leg_space_model`` picks the plant-based model otherwise. Gravity is the
    control plant's."""

    def __init__(self, geometry: GspGeometry) -> None:
        Ixx, Iyy, Izz = geometry.leg_section_inertia
        if not (Ixx == Iyy and Izz == 0.0):
            raise ValueError("the compiled leg-space model needs slender leg sections "
                             "(leg_section_inertia = [I, I, 0]), got "
                             f"{geometry.leg_section_inertia}")
        self.geometry = geometry
        builder = DiagramBuilder()
        gravity = add_gsp(builder, geometry).plant.gravity_field().gravity_vector()
        g = geometry
        self._arguments = (np.ascontiguousarray(g.base_points),
                           np.ascontiguousarray(g.platform_points),
                           np.array(g.platform_inertia), float(g.platform_mass),
                           float(g.leg_section_mass), float(g.leg_section_com_offset),
                           float(Ixx), np.array(gravity))

    def evaluate_into(self, position: np.ndarray, quaternion: np.ndarray, r_dot: np.ndarray,
                      out: np.ndarray) -> None:
        """Writes A, B ṙ, C as the rows of ``out`` (8, 6) (the loop's path: no Python objects
        but the output)."""
        leg_space_kernel(position, quaternion, r_dot, *self._arguments, out)

    def evaluate(self, position: ArrayLike, quaternion: ArrayLike, r_dot: ArrayLike
                 ) -> LegSpaceTerms:
        """A, B ṙ and C at a platform pose and leg velocities (``LegSpaceDynamics.evaluate``'s
        terms)."""
        out = np.empty((8, 6))
        self.evaluate_into(np.asarray(position, float), np.asarray(quaternion, float),
                           np.asarray(r_dot, float), out)
        return LegSpaceTerms(A=out[:6], B_rdot=out[6], C=out[7])


def make_leg_space_model(geometry: GspGeometry) -> CompiledLegSpaceModel | LegSpaceDynamics:
    """The fastest exact leg-space model for ``geometry``: compiled closed form for slender
    leg sections, the control plant's otherwise."""
    try:
        return CompiledLegSpaceModel(geometry)
    except ValueError:
        return LegSpaceDynamics(geometry)
