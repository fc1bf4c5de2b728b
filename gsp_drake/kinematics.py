"""Inverse kinematics, and forward kinematics by the paper's dual-quaternion
Levenberg-Marquardt solve (Sec. 3.1) started from a learned initial guess.

Poses are p_BoPo_B (the platform origin in the base frame, m) and the unit quaternion
(w, x, y, z) of R_BP. The dual quaternion is rho = [zeta; eta] with zeta the rotation
quaternion and eta = 1/2 (0, p) ⊗ zeta.
"""

import dataclasses

import numpy as np
from scipy.linalg.lapack import dposv

from gsp_drake.rotations import (
    left_matrix,
    quaternion_conjugate,
    quaternion_multiply,
    right_matrix,
    rotation_matrix,
)

QUATERNION_NORM_TOLERANCE = 1e-6


def _as_pose_arrays(position, quaternion):
    position = np.asarray(position, dtype=float)
    quaternion = np.asarray(quaternion, dtype=float)
    if position.shape[-1:] != (3,):
        raise ValueError(f"position must have shape (..., 3), got {position.shape}")
    if quaternion.shape[-1:] != (4,):
        raise ValueError(f"quaternion must have shape (..., 4) as (w, x, y, z), got "
                         f"{quaternion.shape}")
    if position.shape[:-1] != quaternion.shape[:-1]:
        raise ValueError(f"position {position.shape} and quaternion {quaternion.shape} "
                         "must share their leading (batch) shape")
    if not (np.all(np.isfinite(position)) and np.all(np.isfinite(quaternion))):
        raise ValueError("position and quaternion must be finite (got NaN or inf)")
    norm = np.linalg.norm(quaternion, axis=-1)
    if np.any(np.abs(norm - 1.0) > QUATERNION_NORM_TOLERANCE):
        worst = norm.flat[np.argmax(np.abs(norm - 1.0))]
        raise ValueError(f"quaternion must be unit (|q| = 1 within "
                         f"{QUATERNION_NORM_TOLERANCE}), got |q| = {worst:.9g}")
    return position, quaternion


def leg_vectors(geometry, position, quaternion):
    """l_i = p_BoPo_B + R_BP p_PoBi_P - p_BoAi_B, shape (..., 6, 3)."""
    position, quaternion = _as_pose_arrays(position, quaternion)
    R_BP = rotation_matrix(quaternion)
    p_BoBi_B = position[..., None, :] + np.einsum("...ij,kj->...ki", R_BP,
                                                  geometry.platform_points)
    return p_BoBi_B - geometry.base_points


def inverse_kinematics(geometry, position, quaternion):
    """Leg lengths r (..., 6) of the pose(s) (position (..., 3), quaternion (..., 4))."""
    return np.linalg.norm(leg_vectors(geometry, position, quaternion), axis=-1)


def dual_quaternion(position, quaternion):
    """rho = [zeta; eta] (..., 8) of a pose."""
    position, quaternion = _as_pose_arrays(position, quaternion)
    p_hat = np.concatenate([np.zeros(position.shape[:-1] + (1,)), position], axis=-1)
    return np.concatenate([quaternion, 0.5 * quaternion_multiply(p_hat, quaternion)], axis=-1)


def pose_from_dual_quaternion(rho):
    """(position, unit quaternion with w >= 0) from rho (..., 8); zeta is normalised first."""
    rho = np.asarray(rho, dtype=float)
    norm = np.linalg.norm(rho[..., :4], axis=-1, keepdims=True)
    zeta = rho[..., :4] / norm
    eta = rho[..., 4:] / norm
    position = 2.0 * quaternion_multiply(eta, quaternion_conjugate(zeta))[..., 1:]
    sign = np.where(zeta[..., :1] < 0, -1.0, 1.0)
    return position, zeta * sign


def fk_quadratic_forms(geometry):
    """Q (8, 8, 8) with the FK equations F_k(rho) = 1/2 rho' Q_k rho - c_k, k = 0..7.

    Rows 0..5 are the legs (Q_i = 2 M_i, c_i = r_i^2, §3 of the equations note), row 6 is
    |zeta|^2 - 1 (Q_6 = M_7, c_6 = 1) and row 7 is zeta . eta (Q_7 = M_8, c_7 = 0). The
    Jacobian row of F_k is (Q_k rho)'.
    """
    a_hat = np.concatenate([np.zeros((6, 1)), geometry.base_points], axis=1)
    b_hat = np.concatenate([np.zeros((6, 1)), geometry.platform_points], axis=1)
    L_a, R_b = left_matrix(a_hat), right_matrix(b_hat)
    Q = np.zeros((8, 8, 8))
    norms = np.sum(a_hat ** 2, axis=1) + np.sum(b_hat ** 2, axis=1)
    eye = np.eye(4)
    for i in range(6):
        M = np.zeros((8, 8))
        M[:4, :4] = norms[i] * eye - (R_b[i].T @ L_a[i] + L_a[i].T @ R_b[i])
        M[4:, :4] = 2.0 * (R_b[i] - L_a[i])
        M[:4, 4:] = M[4:, :4].T
        M[4:, 4:] = 4.0 * eye
        Q[i] = 2.0 * M
    Q[6, :4, :4] = 2.0 * eye
    Q[7, :4, 4:] = eye
    Q[7, 4:, :4] = eye
    return Q


def validate_leg_lengths(geometry, leg_lengths):
    """r as a float array of shape (6,) or (N, 6); ValueError for anything else."""
    r = np.asarray(leg_lengths, dtype=float)
    if r.ndim not in (1, 2) or r.shape[-1] != 6:
        raise ValueError(f"leg lengths must have shape (6,) or (N, 6), got {r.shape}")
    if not np.isfinite(r.sum()):
        raise ValueError("leg lengths must be finite (got NaN or inf)")
    if r.min() <= 0:
        raise ValueError(f"leg lengths must be positive, got min {r.min():.6g} m")
    return r


def _position_tensor():
    """T (12, 4) with p = 2 ((T zeta).reshape(3, 4)) eta, the vector part of 2 eta ⊗ conj(zeta)."""
    T = np.zeros((3, 4, 4))
    for j in range(4):
        zeta = np.eye(4)[j]
        for i in range(4):
            eta = np.eye(4)[i]
            T[:, i, j] = quaternion_multiply(eta, quaternion_conjugate(zeta))[1:]
    return T.reshape(12, 4)


@dataclasses.dataclass
class FkResult:
    """Forward-kinematics solution(s). For a batch, arrays carry a leading axis N.

    ``position`` and ``quaternion`` are NaN wherever ``converged`` is False: a solve that did not
    reach the leg lengths gives no pose. ``residual`` is max_i |r_i(pose) - r_i| (m) at the final
    iterate, ``iterations`` the LM steps taken, ``initial_guess`` the dual quaternion it started
    from.
    """

    position: np.ndarray
    quaternion: np.ndarray
    converged: np.ndarray
    iterations: np.ndarray
    residual: np.ndarray
    initial_guess: np.ndarray


class LevenbergMarquardt:
    """Batched LM on the eight FK quadratics, with the analytic Jacobian and Nielsen's damping
    update. The unknowns are rho; the equations are square (8 x 8), so near a regular solution
    the solve converges quadratically like Gauss-Newton."""

    def __init__(self, geometry, *, max_iterations=50, tolerance=1e-10, initial_damping=1e-8):
        if max_iterations < 1:
            raise ValueError(f"max_iterations must be >= 1, got {max_iterations}")
        if not tolerance > 0:
            raise ValueError(f"tolerance must be positive, got {tolerance}")
        self.geometry = geometry
        self.max_iterations = int(max_iterations)
        self.tolerance = float(tolerance)
        self.initial_damping = float(initial_damping)
        Q = fk_quadratic_forms(geometry)
        self._Q_flat = Q.reshape(64, 8)
        self._Q_flat_T = np.ascontiguousarray(self._Q_flat.T)
        self._eye = np.eye(8)
        # The equation residual at which the leg-length error is far below the tolerance:
        # |F_i| = |r_i(rho)^2 - r_i^2| ≈ 2 r_i |dr_i|.
        self._f_tolerance = 1e-3 * self.tolerance

    def _c(self, r):
        c = np.zeros(r.shape[:-1] + (8,))
        c[..., :6] = r * r
        c[..., 6] = 1.0
        return c

    def solve_one(self, r, rho):
        """Single solve: r (6,), guess rho (8,) -> (rho, iterations). Kept lean: it runs once
        per control step."""
        Q_flat = self._Q_flat
        c = self._c(r)
        J = (Q_flat @ rho).reshape(8, 8)
        F = 0.5 * (J @ rho) - c
        cost = float(F @ F)
        mu = self.initial_damping * float(np.max(np.einsum("ij,ij->j", J, J)))
        eye = self._eye
        nu = 2.0
        cost_tolerance = self._f_tolerance ** 2
        iterations = 0
        while cost > cost_tolerance and iterations < self.max_iterations:
            JT = J.T
            g = JT @ F
            _, delta, info = dposv(JT @ J + mu * eye, g)
            iterations += 1
            if info != 0:
                mu *= nu
                nu *= 2.0
                continue
            rho_new = rho - delta
            J_new = (Q_flat @ rho_new).reshape(8, 8)
            F_new = 0.5 * (J_new @ rho_new) - c
            cost_new = float(F_new @ F_new)
            if cost_new < cost:
                predicted = float(delta @ (mu * delta + g))
                gain = (cost - cost_new) / predicted if predicted > 0 else 1.0
                mu *= max(1.0 / 3.0, 1.0 - (2.0 * gain - 1.0) ** 3)
                nu = 2.0
                rho, J, F, cost = rho_new, J_new, F_new, cost_new
            else:
                mu *= nu
                nu *= 2.0
        return rho, iterations

    def solve_batch(self, r, rho):
        """Batched solve: r (N, 6), guesses rho (N, 8) -> (rho, iterations (N,))."""
        n = r.shape[0]
        rho = rho.copy()
        c = self._c(r)
        iterations = np.zeros(n, dtype=int)

        def evaluate(x, cc):
            J = (x @ self._Q_flat_T).reshape(-1, 8, 8)
            F = 0.5 * np.einsum("nki,ni->nk", J, x) - cc
            return J, F

        J, F = evaluate(rho, c)
        cost = np.einsum("nk,nk->n", F, F)
        mu = self.initial_damping * np.max(np.einsum("nki,nki->ni", J, J), axis=1)
        nu = np.full(n, 2.0)
        eye = np.eye(8)
        active = np.max(np.abs(F), axis=1) > self._f_tolerance
        for _ in range(self.max_iterations):
            idx = np.flatnonzero(active)
            if idx.size == 0:
                break
            Ja, Fa, rhoa = J[idx], F[idx], rho[idx]
            JT = np.swapaxes(Ja, 1, 2)
            g = np.einsum("nij,nj->ni", JT, Fa)
            A = JT @ Ja + mu[idx, None, None] * eye
            delta = np.linalg.solve(A, g[..., None])[..., 0]
            rho_new = rhoa - delta
            J_new, F_new = evaluate(rho_new, c[idx])
            cost_new = np.einsum("nk,nk->n", F_new, F_new)
            iterations[idx] += 1
            better = cost_new < cost[idx]
            predicted = np.einsum("ni,ni->n", delta, mu[idx, None] * delta + g)
            gain = np.where(predicted > 0, (cost[idx] - cost_new) / np.where(
                predicted > 0, predicted, 1.0), 1.0)
            acc, rej = idx[better], idx[~better]
            mu[acc] *= np.maximum(1.0 / 3.0, 1.0 - (2.0 * gain[better] - 1.0) ** 3)
            nu[acc] = 2.0
            rho[acc], J[acc], F[acc], cost[acc] = (rho_new[better], J_new[better],
                                                   F_new[better], cost_new[better])
            mu[rej] *= nu[rej]
            nu[rej] *= 2.0
            active[acc] = np.max(np.abs(F[acc]), axis=1) > self._f_tolerance
        return rho, iterations


class ForwardKinematics:
    """Leg lengths -> platform pose: a learned (or home) initial guess refined by
    ``LevenbergMarquardt``.

    ``initializer`` is "svr" (the paper's), "mlp" (its comparison network), "home", or an
    ``Initializer`` object. Learned initializers are loaded from models/initializers or the cache,
    or trained on first use (see ``gsp_drake.initializers.load_or_train``). ``tolerance`` is the
    largest leg-length residual (m) a pose may have to count as converged.
    """

    def __init__(self, geometry, initializer="svr", *, tolerance=1e-10, max_iterations=50,
                 workspace=None, log=None):
        from gsp_drake.initializers import Initializer, load_or_train

        self.geometry = geometry
        if isinstance(initializer, Initializer):
            initializer.check_geometry(geometry)
            self.initializer = initializer
        elif isinstance(initializer, str):
            self.initializer = load_or_train(initializer, geometry, workspace, log=log)
        else:
            raise ValueError(f"initializer must be 'svr', 'mlp', 'home' or an Initializer, got "
                             f"{initializer!r}")
        self.lm = LevenbergMarquardt(geometry, max_iterations=max_iterations,
                                     tolerance=tolerance)
        self.tolerance = float(tolerance)
        self._T = _position_tensor()

    def initial_guess(self, leg_lengths):
        r = validate_leg_lengths(self.geometry, leg_lengths)
        return self.initializer.guess(r)

    def solve(self, leg_lengths, initial_guess=None):
        """Solves for r (6,) or (N, 6). ``initial_guess`` (dual quaternion(s), e.g. the previous
        solution's ``dual_quaternion(position, quaternion)``) replaces the initializer: the warm
        start of a control loop."""
        r = validate_leg_lengths(self.geometry, leg_lengths)
        single = r.ndim == 1
        if initial_guess is None:
            rho0 = self.initializer.guess(r)
        else:
            rho0 = np.asarray(initial_guess, dtype=float)
            if rho0.shape != r.shape[:-1] + (8,) or not np.all(np.isfinite(rho0)):
                raise ValueError(f"initial_guess must be finite with shape "
                                 f"{r.shape[:-1] + (8,)}, got {rho0.shape}")
        if single:
            rho, iterations = self.lm.solve_one(r, rho0)
            return self._result_one(r, rho, iterations, rho0)
        rho, iterations = self.lm.solve_batch(r, rho0)
        return self._result(r, rho, iterations, rho0)

    def _result_one(self, r, rho, iterations, rho0):
        """``_result`` for one solve, in a handful of numpy calls (the control-loop path).

        rho is first made an exact unit dual quaternion (zeta normalised, eta projected onto
        zeta's orthogonal complement), so that the leg lengths of the pose it stands for are
        exactly sqrt(rho' M_i rho)."""
        norm = np.sqrt(rho[:4] @ rho[:4])
        if not (norm > 0 and np.isfinite(rho @ rho)):
            return self._failed_one(np.inf, iterations, rho0)
        zeta = rho[:4] / norm
        eta = rho[4:] / norm
        eta = eta - (zeta @ eta) * zeta
        rho_n = np.concatenate([zeta, eta])
        quad = (self.lm._Q_flat @ rho_n).reshape(8, 8) @ rho_n
        residual = float(np.max(np.abs(np.sqrt(0.5 * quad[:6]) - r)))
        if not residual <= self.tolerance:
            return self._failed_one(residual, iterations, rho0)
        position = 2.0 * ((self._T @ zeta).reshape(3, 4) @ eta)
        quaternion = zeta if zeta[0] >= 0 else -zeta
        return FkResult(position=position, quaternion=quaternion, converged=True,
                        iterations=iterations, residual=residual, initial_guess=rho0)

    @staticmethod
    def _failed_one(residual, iterations, rho0):
        return FkResult(position=np.full(3, np.nan), quaternion=np.full(4, np.nan),
                        converged=False, iterations=iterations, residual=residual,
                        initial_guess=rho0)

    def _result(self, r, rho, iterations, rho0):
        with np.errstate(invalid="ignore", divide="ignore"):
            position, quaternion = pose_from_dual_quaternion(rho)
            finite = np.all(np.isfinite(position), axis=-1) & np.all(np.isfinite(quaternion),
                                                                      axis=-1)
            safe_p = np.where(finite[..., None], position, 0.0)
            safe_q = np.where(finite[..., None], quaternion, np.array([1.0, 0, 0, 0]))
            legs = np.linalg.norm(leg_vectors(self.geometry, safe_p, safe_q), axis=-1)
        residual = np.where(finite, np.max(np.abs(legs - r), axis=-1), np.inf)
        converged = finite & (residual <= self.tolerance)
        position = np.where(converged[..., None], position, np.nan)
        quaternion = np.where(converged[..., None], quaternion, np.nan)
        return FkResult(position=position, quaternion=quaternion, converged=converged,
                        iterations=np.asarray(iterations), residual=residual,
                        initial_guess=rho0)
