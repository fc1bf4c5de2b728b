"""Compiled (numba) Levenberg-Marquardt kernels for the eight FK quadratics, and the leg
Jacobian's condition number at a solution (how far to trust it).

At 8 x 8, numpy's per-call cost (a few µs a call) is most of an LM iteration; compiled, one
solve takes a few µs, which the 1 kHz control loop and the batch study both need.
Equations: F_k(rho) = 1/2 rho' Q_k rho - c_k, Jacobian row k = (Q_k rho)' (see
``gsp_drake.kinematics.fk_quadratic_forms``).
"""

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

from gsp_drake.jacobian import leg_jacobian_rows
from gsp_drake.kinematics.rotations import rotation_matrix_of
from gsp_drake.small_matrices import invert_into

_Array = NDArray[np.float64]


@njit(cache=True)
def _evaluate(Q: _Array, rho: _Array, c: _Array, J: _Array, F: _Array) -> float:
    cost = 0.0
    for k in range(8):
        s = 0.0
        for i in range(8):
            acc = 0.0
            for j in range(8):
                acc += Q[k, i, j] * rho[j]
            J[k, i] = acc
            s += acc * rho[i]
        F[k] = 0.5 * s - c[k]
        cost += F[k] * F[k]
    return cost


@njit(cache=True)
def _damped_step(J: _Array, F: _Array, mu: float, L: _Array, delta: _Array) -> bool:
    """delta = (J'J + mu I)^-1 J'F by Cholesky; False if not positive definite."""
    g = np.empty(8)
    for i in range(8):
        acc = 0.0
        for k in range(8):
            acc += J[k, i] * F[k]
        g[i] = acc
        for j in range(i + 1):
            acc = 0.0
            for k in range(8):
                acc += J[k, i] * J[k, j]
            L[i, j] = acc
        L[i, i] += mu
    for j in range(8):
        s = L[j, j]
        for k in range(j):
            s -= L[j, k] * L[j, k]
        if not s > 0.0:
            return False
        L[j, j] = math.sqrt(s)
        for i in range(j + 1, 8):
            s = L[i, j]
            for k in range(j):
                s -= L[i, k] * L[j, k]
            L[i, j] = s / L[j, j]
    for i in range(8):
        s = g[i]
        for k in range(i):
            s -= L[i, k] * delta[k]
        delta[i] = s / L[i, i]
    for i in range(7, -1, -1):
        s = delta[i]
        for k in range(i + 1, 8):
            s -= L[k, i] * delta[k]
        delta[i] = s / L[i, i]
    return True


@njit(cache=True)
def _solve(Q: _Array, r: _Array, rho0: _Array, f_tolerance: float, max_iterations: int,
           initial_damping: float, rho_out: _Array) -> int:
    """LM from rho0; writes the final iterate to rho_out and returns the steps taken.
    Marquardt's update: mu x0.1 after a step that lowers |F|^2, x10 after one that does not."""
    c = np.empty(8)
    for i in range(6):
        c[i] = r[i] * r[i]
    c[6] = 1.0
    c[7] = 0.0
    rho = rho0.copy()
    trial = np.empty(8)
    delta = np.empty(8)
    J = np.empty((8, 8))
    F = np.empty(8)
    J_trial = np.empty((8, 8))
    F_trial = np.empty(8)
    L = np.empty((8, 8))
    cost = _evaluate(Q, rho, c, J, F)
    trace = 0.0
    for k in range(8):
        for i in range(8):
            trace += J[k, i] * J[k, i]
    mu = initial_damping * trace / 8.0
    cost_tolerance = f_tolerance * f_tolerance
    iterations = 0
    while cost > cost_tolerance and iterations < max_iterations:
        iterations += 1
        if _damped_step(J, F, mu, L, delta):
            for i in range(8):
                trial[i] = rho[i] - delta[i]
            cost_trial = _evaluate(Q, trial, c, J_trial, F_trial)
            if cost_trial < cost:
                rho[:] = trial
                J[:, :] = J_trial
                F[:] = F_trial
                cost = cost_trial
                mu *= 0.1
                continue
        mu = 10.0 * mu + 1e-12
    rho_out[:] = rho
    return iterations


@njit(cache=True)
def _finish(Q: _Array, r: _Array, rho: _Array, pose_out: _Array) -> float:
    """Makes rho an exact unit dual quaternion (zeta normalised, w >= 0, eta projected onto
    zeta's orthogonal complement) in place, writes (p, zeta) to pose_out (7,), and returns
    max_i |r_i(pose) - r_i|, using r_i(pose)^2 = rho' M_i rho; inf if rho is degenerate."""
    norm = math.sqrt(rho[0] ** 2 + rho[1] ** 2 + rho[2] ** 2 + rho[3] ** 2)
    if not (norm > 0.0 and norm < math.inf):
        return math.inf
    for i in range(8):
        rho[i] /= norm
    if rho[0] < 0.0:
        for i in range(8):
            rho[i] = -rho[i]
    dot = rho[0] * rho[4] + rho[1] * rho[5] + rho[2] * rho[6] + rho[3] * rho[7]
    for i in range(4):
        rho[4 + i] -= dot * rho[i]
    residual = 0.0
    for k in range(6):
        s = 0.0
        for i in range(8):
            acc = 0.0
            for j in range(8):
                acc += Q[k, i, j] * rho[j]
            s += acc * rho[i]
        e = abs(math.sqrt(max(0.5 * s, 0.0)) - r[k])
        if not e <= residual:
            residual = e if e == e else math.inf
    w, x, y, z, a, b, cc, d = rho[0], rho[1], rho[2], rho[3], rho[4], rho[5], rho[6], rho[7]
    # p = 2 eta ⊗ conj(zeta), vector part: 2 (w e - a v + v x e), v = (x, y, z), e = (b, c, d).
    pose_out[0] = 2.0 * (w * b - a * x + y * d - z * cc)
    pose_out[1] = 2.0 * (w * cc - a * y + z * b - x * d)
    pose_out[2] = 2.0 * (w * d - a * z + x * cc - y * b)
    pose_out[3] = w
    pose_out[4] = x
    pose_out[5] = y
    pose_out[6] = z
    return residual


@njit(cache=True)
def solve_one(Q: _Array, r: _Array, rho0: _Array, f_tolerance: float, max_iterations: int,
              initial_damping: float) -> tuple[_Array, _Array, float, int]:
    """One solve: (rho (8,), pose (7,) = p and zeta, residual, iterations)."""
    rho = np.empty(8)
    iterations = _solve(Q, r, rho0, f_tolerance, max_iterations, initial_damping, rho)
    pose = np.empty(7)
    residual = _finish(Q, r, rho, pose)
    return rho, pose, residual, iterations


@njit(cache=True)
def solve_many(Q: _Array, R: _Array, RHO0: _Array, f_tolerance: float, max_iterations: int,
               initial_damping: float) -> tuple[_Array, _Array, _Array, NDArray[np.int64]]:
    """Batched ``solve_one`` over the rows of R (N, 6) and RHO0 (N, 8)."""
    n = R.shape[0]
    rho = np.empty((n, 8))
    pose = np.empty((n, 7))
    residual = np.empty(n)
    iterations = np.empty(n, dtype=np.int64)
    for m in range(n):
        iterations[m] = _solve(Q, R[m], RHO0[m], f_tolerance, max_iterations, initial_damping,
                               rho[m])
        residual[m] = _finish(Q, R[m], rho[m], pose[m])
    return rho, pose, residual, iterations


@njit(cache=True)
def solve_into(Q: _Array, r: _Array, rho0: _Array, f_tolerance: float, max_iterations: int,
               initial_damping: float, tolerance: float, pose_out: _Array, status_out: _Array,
               rho_out: _Array) -> bool:
    """``solve_one`` writing into caller arrays (a control loop's state): pose_out (7,) = p and
    zeta, rho_out (8,), status_out[0:3] = (converged, iterations, residual). Returns whether
    it converged (residual <= tolerance); the outputs are left alone when it did not."""
    rho = np.empty(8)
    iterations = _solve(Q, r, rho0, f_tolerance, max_iterations, initial_damping, rho)
    pose = np.empty(7)
    residual = _finish(Q, r, rho, pose)
    status_out[1] = iterations
    status_out[2] = residual
    if not residual <= tolerance:
        status_out[0] = 0.0
        return False
    status_out[0] = 1.0
    pose_out[:] = pose
    rho_out[:] = rho
    return True


@njit(cache=True)
def leg_jacobian_condition(pose: _Array, base: _Array, platform: _Array) -> tuple[float, float]:
    """(‖J‖_F ‖J⁻¹‖_F, ‖J⁻¹‖_F) of the leg Jacobian J (``gsp_drake.jacobian``: rows
    [u_iᵀ, (R b_i × u_i)ᵀ], ṙ = J [v; ω]) at pose = (p, quaternion w-x-y-z): the Frobenius
    condition number (at least the 2-norm one, at most 6 times it) and the norm that bounds
    how far leg-length errors move the pose, |δ[p; θ]| ≤ ‖J⁻¹‖ |δr|. J⁻¹ by
    ``small_matrices.invert_into`` (no LAPACK call: about a microsecond). inf where J is
    singular."""
    R = rotation_matrix_of(pose[3], pose[4], pose[5], pose[6])
    arms = np.empty((6, 3))
    for i in range(6):
        for k in range(3):
            arms[i, k] = R[k, 0] * platform[i, 0] + R[k, 1] * platform[i, 1] + \
                R[k, 2] * platform[i, 2]
    J = np.empty((6, 6))
    lengths = np.empty(6)
    leg_jacobian_rows(pose[:3], arms, base, J, lengths)
    for i in range(6):
        if not lengths[i] > 0.0:
            return math.inf, math.inf
    J_inverse = np.empty((6, 6))
    if not invert_into(J, J_inverse):
        return math.inf, math.inf
    norm_j = 0.0
    norm_inv = 0.0
    for i in range(6):
        for j in range(6):
            norm_j += J[i, j] * J[i, j]
            norm_inv += J_inverse[i, j] * J_inverse[i, j]
    return math.sqrt(norm_j) * math.sqrt(norm_inv), math.sqrt(norm_inv)


@njit(cache=True)
def estimate_into(Q: _Array, r: _Array, rho0: _Array, f_tolerance: float, max_iterations: int,
                  initial_damping: float, tolerance: float, base: _Array, platform: _Array,
                  condition_limit: float, pose_out: _Array, status_out: _Array, rho_out: _Array
                  ) -> bool:
    """``solve_into`` and, when it converged, the leg Jacobian's condition number at the pose
    in status_out[4] and 1.0 in status_out[5] where it is above ``condition_limit`` (else
    0.0): the FK estimator's step in one compiled call. Returns whether it converged."""
    if not solve_into(Q, r, rho0, f_tolerance, max_iterations, initial_damping, tolerance,
                      pose_out, status_out, rho_out):
        return False
    condition = leg_jacobian_condition(pose_out, base, platform)[0]
    status_out[4] = condition
    status_out[5] = 1.0 if condition > condition_limit else 0.0
    return True


@njit(cache=True)
def leg_jacobian_conditions(poses: _Array, base: _Array, platform: _Array) -> tuple[_Array, _Array]:
    """``leg_jacobian_condition`` of each row of poses (N, 7)."""
    n = poses.shape[0]
    condition = np.empty(n)
    inverse_norm = np.empty(n)
    for k in range(n):
        condition[k], inverse_norm[k] = leg_jacobian_condition(poses[k], base, platform)
    return condition, inverse_norm
