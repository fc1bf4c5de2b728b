"""Forward kinematics by the paper's dual-quaternion Levenberg-Marquardt solve (Sec. 3.1,
Eqs. 5-12) started from a learned initial guess (Sec. 3.1.2).

Poses and dual quaternions as in ``gsp_drake.kinematics.poses``.
"""

import dataclasses
import math
from collections.abc import Callable

import numpy as np

from gsp_drake.geometry import GspGeometry
from gsp_drake.kinematics import lm_kernels
from gsp_drake.kinematics.initializers import Initializer, load_or_train
from gsp_drake.kinematics.rotations import left_matrix, right_matrix
from gsp_drake.kinematics.workspace import Workspace


def fk_quadratic_forms(geometry: GspGeometry) -> np.ndarray:
    """The quadratic forms of the eight FK equations F_k(rho) = 1/2 rho' Q_k rho - c_k.

    Rows 0..5 are the legs (Q_i = 2 M_i, c_i = r_i^2, paper Sec. 3.1.2), row 6 is
    |zeta|^2 - 1 (Q_6 = M_7, c_6 = 1) and row 7 is zeta . eta (Q_7 = M_8, c_7 = 0). The
    Jacobian row of F_k is (Q_k rho)'.

    Args:
        geometry: the platform.

    Returns:
        Q (8, 8, 8), k = 0..7.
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


def validate_leg_lengths(geometry: GspGeometry, leg_lengths: np.ndarray, *,
                         offsets: np.ndarray | None = None) -> np.ndarray:
    """Leg lengths checked for a solve.

    Args:
        geometry: the platform (kept for the callers' symmetry; the check is of the values).
        leg_lengths: r, (6,) or (N, 6) (m).
        offsets: leg reading offsets (6,): r are then readings, and r + offsets must be
            positive.

    Returns:
        r as a float array of shape (6,) or (N, 6).

    Raises:
        ValueError: another shape, NaN or inf, or a non-positive length.
    """
    r = np.asarray(leg_lengths, dtype=float)
    if r.ndim not in (1, 2) or r.shape[-1] != 6:
        raise ValueError(f"leg lengths must have shape (6,) or (N, 6), got {r.shape}")
    true = r if offsets is None else r + offsets
    if r.ndim == 1:
        values = true.tolist()  # six Python floats check faster than numpy reductions
        if all(0.0 < v < math.inf for v in values):
            return r
    elif bool(((true > 0) & (true < math.inf)).all()):
        return r
    if not np.all(np.isfinite(r)):
        raise ValueError("leg lengths must be finite (got NaN or inf)")
    raise ValueError(f"leg lengths must be positive, got min {true.min():.6g} m"
                     + ("" if offsets is None else " (reading + leg_reading_offsets)"))


@dataclasses.dataclass
class FkResult:
    """Forward-kinematics solution(s). For a batch, arrays carry a leading axis N.

    ``position`` and ``quaternion`` are NaN wherever ``converged`` is False: a solve that did not
    reach the leg lengths gives no pose. ``residual`` is max_i |r_i(pose) - r_i| (m) at the final
    iterate, ``iterations`` the LM steps taken, ``initial_guess`` the dual quaternion it started
    from, ``dual_quaternion`` the solution's (NaN where not converged): pass it as the next
    solve's ``initial_guess`` to warm-start.

    How much to trust a converged pose: ``condition_number`` is the leg Jacobian's (Frobenius)
    condition number at it, ``pose_error_bound`` the first-order bound ‖J⁻¹‖ √6 · residual on its
    error (m for the position, rad for the rotation), and ``ill_conditioned`` flags a solve near
    a singularity (condition number above the solver's ``condition_limit``): leg-length errors
    move such a pose by much more than themselves, and a nearby assembly mode may be the one
    found.

    Attributes:
        position: (3,) or (N, 3), p_BoPo_B (m); NaN where not converged.
        quaternion: (4,) or (N, 4), (w, x, y, z) with w >= 0; NaN where not converged.
        converged: whether the leg-length residual is within the solver's tolerance.
        iterations: the LM steps taken.
        residual: max_i |r_i(pose) - r_i| at the final iterate (m).
        initial_guess: the dual quaternion(s) the solve started from.
        dual_quaternion: the solution's unit dual quaternion (a warm start); NaN where not
            converged.
        condition_number: the leg Jacobian's (Frobenius) condition number at the pose.
        pose_error_bound: the first-order bound on the pose's error (m, rad).
        ill_conditioned: a converged solve above the solver's ``condition_limit``.
    """

    # One solve gives Python scalars where a batch gives arrays (N,).
    position: np.ndarray
    quaternion: np.ndarray
    converged: np.ndarray | bool
    iterations: np.ndarray | int
    residual: np.ndarray | float
    initial_guess: np.ndarray
    dual_quaternion: np.ndarray | None = None  # the solution's unit dual quaternion (a warm start)
    condition_number: np.ndarray | float | None = None
    pose_error_bound: np.ndarray | float | None = None
    ill_conditioned: np.ndarray | bool | None = None


class LevenbergMarquardt:
    """LM on the eight FK quadratics F_k(rho) = 1/2 rho' Q_k rho - c_k with the analytic
    Jacobian (rows (Q_k rho)') and Marquardt's damping update, compiled (``lm_kernels``).

    ``solve`` returns the final iterates made exact unit dual quaternions, the poses they stand
    for (p, zeta), the leg-length residuals max_i |r_i(pose) - r_i| and the steps taken.

    Both solves take the legs' readings: the geometry's ``leg_reading_offsets`` are added here,
    the one place every FK solve (``ForwardKinematics``, the loop's estimator) passes through,
    so r_i above is the true length, reading_i + offset_i.

    Args:
        geometry: the platform (its joints and ``leg_reading_offsets``).
        max_iterations: the most LM steps per solve, >= 1.
        tolerance: the leg-length residual (m) a converged solve reaches, > 0.
        initial_damping: Marquardt's damping at the first step.

    Raises:
        ValueError: ``max_iterations`` below 1 or a non-positive ``tolerance``.
    """

    def __init__(self, geometry: GspGeometry, *, max_iterations: int = 50,
                 tolerance: float = 1e-10, initial_damping: float = 1e-8) -> None:
        if int(max_iterations) < 1:
            raise ValueError(f"max_iterations must be >= 1, got {max_iterations}")
        if not tolerance > 0:
            raise ValueError(f"tolerance must be positive, got {tolerance}")
        self.geometry = geometry
        self.max_iterations = int(max_iterations)
        self.tolerance = float(tolerance)
        self.initial_damping = float(initial_damping)
        self.Q = np.ascontiguousarray(fk_quadratic_forms(geometry))
        # Iterate until |F| is below this: |F_i| = |r_i(rho)^2 - r_i^2| ≈ 2 r_i |dr_i|, so the
        # leg-length error is then a small fraction of the tolerance for legs up to a few metres.
        self.f_tolerance = 1e-2 * self.tolerance
        offsets = np.array(geometry.leg_reading_offsets, dtype=float)
        # None: readings are true
        self.offsets: np.ndarray | None = offsets if np.any(offsets != 0.0) else None

    def true_lengths(self, r: np.ndarray) -> np.ndarray:
        """The true leg lengths of readings.

        Args:
            r: readings (6,) or (N, 6) (m).

        Returns:
            r + the leg reading offsets (r itself when they are zero).
        """
        return r if self.offsets is None else r + self.offsets

    def solve_into(self, r: np.ndarray, rho0: np.ndarray, pose_out: np.ndarray,
                   status_out: np.ndarray, rho_out: np.ndarray) -> bool:
        """One solve written into the caller's arrays: the allocation-free path of a loop.

        Args:
            r: the six readings (m).
            rho0: the initial dual quaternion (8,).
            pose_out: (7,) receives (p, quaternion).
            status_out: receives the solve's status (``lm_kernels.solve_into``).
            rho_out: (8,) receives the solution's dual quaternion.

        Returns:
            Whether it converged.
        """
        return lm_kernels.solve_into(self.Q, self.true_lengths(r), rho0, self.f_tolerance,
                                     self.max_iterations, self.initial_damping, self.tolerance,
                                     pose_out, status_out, rho_out)

    def solve(self, r: np.ndarray, rho0: np.ndarray
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray | float, np.ndarray | int]:
        """LM from the given guesses.

        Args:
            r: readings (6,) or (N, 6) (m).
            rho0: initial dual quaternions of the same batch shape, (8,) or (N, 8).

        Returns:
            (rho, pose, residual, iterations): the unit dual quaternions, the poses
            (p, quaternion), the leg-length residuals (m) and the steps taken (a float and an
            int for one solve).
        """
        kernel = lm_kernels.solve_one if r.ndim == 1 else lm_kernels.solve_many
        return kernel(self.Q, np.ascontiguousarray(self.true_lengths(r)),
                      np.ascontiguousarray(rho0), self.f_tolerance, self.max_iterations,
                      self.initial_damping)


class ForwardKinematics:
    """Leg lengths -> platform pose: a learned (or home) initial guess refined by
    ``LevenbergMarquardt``. The leg lengths given are the sensors' readings; the geometry's
    ``leg_reading_offsets`` (zero by default) make them true lengths.

    ``initializer`` is "svr" (the paper's), "mlp" (its comparison network), "home", or an
    ``Initializer`` object. Learned initializers are loaded from models/initializers or the cache,
    or trained on first use (see ``initializers.load_or_train``). ``tolerance`` is the largest
    leg-length residual (m) a pose may have to count as converged; ``condition_limit`` the
    leg Jacobian condition number above which a converged solve is flagged ill-conditioned.

    Args:
        geometry: the platform.
        initializer: "svr", "mlp", "home" or an ``Initializer`` for this geometry.
        tolerance: the largest leg-length residual (m) of a converged solve.
        max_iterations: the most LM steps per solve.
        workspace: the workspace a learned initializer is trained on (default
            ``Workspace()``).
        log: where training reports its progress (default: nowhere).
        condition_limit: the condition number above which a solve is ill-conditioned, >= 1.

    Raises:
        ValueError: an unknown initializer, one trained for another geometry, or a
            ``condition_limit`` below 1.
    """

    def __init__(self, geometry: GspGeometry, initializer: str | Initializer = "svr", *,
                 tolerance: float = 1e-10, max_iterations: int = 50,
                 workspace: Workspace | None = None,
                 log: Callable[[str], object] | None = None, condition_limit: float = 1e4
                 ) -> None:
        if not condition_limit >= 1:
            raise ValueError(f"condition_limit must be >= 1, got {condition_limit}")
        self.condition_limit = float(condition_limit)
        self.geometry = geometry
        self._base = np.ascontiguousarray(geometry.base_points)
        self._platform = np.ascontiguousarray(geometry.platform_points)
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

    def estimate_into(self, r: np.ndarray, rho0: np.ndarray, pose_out: np.ndarray,
                      status_out: np.ndarray, rho_out: np.ndarray) -> bool:
        """``LevenbergMarquardt.solve_into`` from ``rho0`` and, when it converged, the
        condition number at the pose in ``status_out[4]`` and whether it is above
        ``condition_limit`` in ``status_out[5]`` (``FkEstimator``'s status), in one compiled
        call: the FK estimator's step.

        Args:
            r: the six readings (m).
            rho0: the initial dual quaternion (8,).
            pose_out: (7,) receives (p, quaternion).
            status_out: (6,) receives (converged, iterations, residual) and, when converged,
                (condition number, ill-conditioned) in its places 4 and 5.
            rho_out: (8,) receives the solution's dual quaternion.

        Returns:
            Whether it converged (the outputs but ``status_out[:3]`` are left alone if not).
        """
        lm = self.lm
        return lm_kernels.estimate_into(lm.Q, lm.true_lengths(r), rho0, lm.f_tolerance,
                                        lm.max_iterations, lm.initial_damping, lm.tolerance,
                                        self._base, self._platform, self.condition_limit,
                                        pose_out, status_out, rho_out)

    def condition_of(self, pose: np.ndarray) -> float:
        """The leg Jacobian's (Frobenius) condition number at a pose.

        Args:
            pose: (7,) = (p, quaternion w-x-y-z).

        Returns:
            The condition number.
        """
        return lm_kernels.leg_jacobian_condition(pose, self._base, self._platform)[0]

    def initial_guess(self, leg_lengths: np.ndarray) -> np.ndarray:
        """The initializer's guess for leg readings (what ``solve`` starts from).

        Args:
            leg_lengths: readings (6,) or (N, 6) (m).

        Returns:
            Dual quaternions (8,) or (N, 8).

        Raises:
            ValueError: bad leg lengths (see ``validate_leg_lengths``).
        """
        r = validate_leg_lengths(self.geometry, leg_lengths, offsets=self.lm.offsets)
        return self.initializer.guess(self.lm.true_lengths(r))

    def solve(self, leg_lengths: np.ndarray, initial_guess: np.ndarray | None = None
              ) -> FkResult:
        """The platform pose(s) of leg readings.

        Args:
            leg_lengths: readings r (6,) or (N, 6) (m).
            initial_guess: dual quaternion(s) (8,) or (N, 8) that replace the initializer's
                guess, e.g. the previous solution's ``dual_quaternion``: the warm start of a
                control loop.

        Returns:
            The solution(s); position and quaternion are NaN where it did not converge.

        Raises:
            ValueError: bad leg lengths or a guess of the wrong shape or not finite.
        """
        r = validate_leg_lengths(self.geometry, leg_lengths, offsets=self.lm.offsets)
        single = r.ndim == 1
        if initial_guess is None:
            rho0 = self.initializer.guess(self.lm.true_lengths(r))
        else:
            rho0 = np.asarray(initial_guess, dtype=float)
            if rho0.shape != r.shape[:-1] + (8,) or not math.isfinite(rho0.sum()):
                raise ValueError(f"initial_guess must be finite with shape "
                                 f"{r.shape[:-1] + (8,)}, got {rho0.shape}")
        rho, pose, residual, iterations = self.lm.solve(r, rho0)
        if single:
            if residual <= self.tolerance:
                condition, inverse = lm_kernels.leg_jacobian_condition(pose, self._base,
                                                                       self._platform)
                return FkResult(position=pose[:3], quaternion=pose[3:], converged=True,
                                iterations=iterations, residual=residual, initial_guess=rho0,
                                dual_quaternion=rho, condition_number=condition,
                                pose_error_bound=inverse * math.sqrt(6.0) * residual,
                                ill_conditioned=condition > self.condition_limit)
            return FkResult(position=np.full(3, np.nan), quaternion=np.full(4, np.nan),
                            converged=False, iterations=iterations, residual=residual,
                            initial_guess=rho0, dual_quaternion=np.full(8, np.nan),
                            condition_number=math.nan, pose_error_bound=math.nan,
                            ill_conditioned=False)
        converged = residual <= self.tolerance
        pose[~converged] = np.nan
        rho[~converged] = np.nan
        conditions, inverses = lm_kernels.leg_jacobian_conditions(pose, self._base,
                                                                  self._platform)
        conditions[~converged] = np.nan
        bound = inverses * np.sqrt(6.0) * residual
        bound[~converged] = np.nan
        return FkResult(position=pose[:, :3], quaternion=pose[:, 3:], converged=converged,
                        iterations=iterations, residual=residual, initial_guess=rho0,
                        dual_quaternion=rho, condition_number=conditions,
                        pose_error_bound=bound,
                        ill_conditioned=converged & (conditions > self.condition_limit))
