"""Case 4: the forward-kinematics study (the paper's Fig. 15, and more).

For random reachable poses and each initial guess (svr, mlp, home, and a warm start from a
nearby pose, as in a control loop) it measures the time of the guess and of the LM refinement
(single solves and the whole batch), the LM iterations, how often the solve lands on the true
pose rather than another assembly mode, the pose error, the initial-guess error, and the time
of the peer a user would reach for, ``scipy.optimize.least_squares(method="lm")``, from the
same guesses. ``gsp_drake.paper.fk_report`` writes what it measures.
"""

import dataclasses
import sys
import time
from collections.abc import Callable
from typing import Any, cast

import numpy as np
from tqdm import tqdm

from gsp_drake.geometry import GspGeometry
from gsp_drake.kinematics.forward import FkResult, ForwardKinematics, fk_quadratic_forms
from gsp_drake.kinematics.initializers import MlpInitializer, SvrInitializer, load_or_train
from gsp_drake.kinematics.poses import (
    dual_quaternion,
    inverse_kinematics,
    pose_from_dual_quaternion,
)
from gsp_drake.kinematics.rotations import (
    quaternion_from_rotation_vector,
    quaternion_multiply,
    rotation_angle_between,
)
from gsp_drake.kinematics.workspace import Workspace, sample_poses

# The warm start guesses the pose one control step (1 ms) earlier on a fast motion: 0.5 mm and
# 0.05 degrees away from the true pose, in a random direction.
WARM_START_TRANSLATION_M = 5e-4
WARM_START_ROTATION_DEG = 0.05
TRUE_POSE_POSITION_M = 1e-6
TRUE_POSE_ROTATION_RAD = 1e-6


def _stats(seconds: list[float]) -> dict[str, float]:
    """The median and 95th percentile of durations, in µs."""
    values = np.asarray(seconds)
    return {"median_us": float(np.median(values) * 1e6),
            "p95_us": float(np.percentile(values, 95) * 1e6)}


def _pose_errors(position: np.ndarray, quaternion: np.ndarray, p_true: np.ndarray,
                 q_true: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    with np.errstate(invalid="ignore"):
        return (np.linalg.norm(position - p_true, axis=-1),
                rotation_angle_between(quaternion, q_true))


def warm_start_guesses(position: np.ndarray, quaternion: np.ndarray,
                       rng: np.random.Generator) -> np.ndarray:
    """Dual quaternions of poses a small random step away from the given ones."""
    n = position.shape[0]

    def direction() -> np.ndarray:
        d = rng.normal(size=(n, 3))
        return d / np.linalg.norm(d, axis=1, keepdims=True)

    p = position + WARM_START_TRANSLATION_M * direction()
    dq = quaternion_from_rotation_vector(np.deg2rad(WARM_START_ROTATION_DEG) * direction())
    return dual_quaternion(p, quaternion_multiply(dq, quaternion))


def _scipy_solver(geometry: GspGeometry) -> Callable[[np.ndarray, np.ndarray], np.ndarray]:
    from scipy.optimize import least_squares

    Q = fk_quadratic_forms(geometry)
    Q_flat = Q.reshape(64, 8)

    def solve(r: np.ndarray, rho0: np.ndarray) -> np.ndarray:
        c = np.concatenate([r * r, [1.0, 0.0]])

        def fun(rho: np.ndarray) -> np.ndarray:
            return 0.5 * ((Q_flat @ rho).reshape(8, 8) @ rho) - c

        def jac(rho: np.ndarray) -> np.ndarray:
            return (Q_flat @ rho).reshape(8, 8)

        return least_squares(fun, rho0, jac=jac, method="lm", xtol=1e-15, ftol=1e-15,
                             gtol=1e-15).x

    return solve


def run_study(points: int = 2000, seed: int = 1, geometry: GspGeometry | None = None,
              workspace: Workspace | None = None, scipy_points: int | None = None,
              log: Callable[[str], object] = print, progress: bool = True) -> dict[str, Any]:
    """Runs the study; returns a JSON-ready dict (``fk_report.write_outputs`` writes it)."""
    if points < 1:
        raise ValueError(f"points must be >= 1, got {points}")
    geometry = geometry or GspGeometry.default()
    workspace = workspace or Workspace()
    rng = np.random.default_rng(seed)
    p_true, q_true = sample_poses(geometry, workspace, points, rng)
    r = inverse_kinematics(geometry, p_true, q_true)
    scipy_solve = _scipy_solver(geometry)
    scipy_points = points if scipy_points is None else min(points, scipy_points)
    results = {}
    solvers = {kind: ForwardKinematics(geometry, load_or_train(kind, geometry, workspace, log))
               for kind in ("svr", "mlp", "home")}
    warm_guesses = warm_start_guesses(p_true, q_true, rng)
    bar = tqdm(total=4 * points, desc="FK study", unit="solve", file=sys.stderr,
               disable=None if progress else True)
    for name in ("svr", "mlp", "home", "warm_start"):
        bar.set_postfix_str(name)
        fk = solvers["svr" if name == "warm_start" else name]
        warm = warm_guesses if name == "warm_start" else None
        log(f"  {name}: {points} single solves ...")
        single = _single_solves(fk, r, warm, bar)
        batch = _batch_solves(fk, r, warm)
        log(f"  {name}: scipy least_squares(method='lm') on {scipy_points} points ...")
        t_scipy, scipy_true = _scipy_solves(scipy_solve, r, single.guesses, p_true, q_true,
                                            scipy_points)
        results[name] = _initializer_summary(single, batch, t_scipy, scipy_true, p_true,
                                             q_true)
    bar.close()
    svr_info = cast(SvrInitializer, solvers["svr"].initializer).info
    return {
        "points": points, "seed": seed, "workspace": workspace.__dict__,
        "geometry_fingerprint": geometry.fingerprint(),
        "svr_support_vectors": svr_info.get("support_vectors"),
        "svr_training_seconds": svr_info.get("training_seconds"),
        "mlp_training_seconds": cast(MlpInitializer, solvers["mlp"].initializer).info.get(
            "training_seconds"),
        "warm_start": {"translation_m": WARM_START_TRANSLATION_M,
                       "rotation_deg": WARM_START_ROTATION_DEG},
        "initializers": results,
    }


@dataclasses.dataclass
class _SingleSolves:
    """One initializer's single solves, one entry per point: the guess's, the LM's and (not
    for the warm start) a whole solve's times, and what each solve gave."""

    t_guess: list[float]
    t_lm: list[float]
    t_total: list[float]
    iterations: np.ndarray
    positions: np.ndarray
    quaternions: np.ndarray
    converged: np.ndarray
    residual: list[float]
    guesses: np.ndarray


@dataclasses.dataclass
class _BatchSolves:
    """One initializer's batch solves (5 repeats): their times and the last batch's result."""

    times: list[float]
    guess_times: list[float]
    result: FkResult


def _single_solves(fk: ForwardKinematics, r: np.ndarray, warm: np.ndarray | None,
                   bar: tqdm) -> _SingleSolves:
    """Every point solved alone, from the initializer's guess (``warm`` None) or from the
    warm-start guesses, timed."""
    points = len(r)
    t_guess, t_lm, t_total, iterations = [], [], [], []
    positions, quaternions, converged, residual = [], [], [], []
    guesses = np.empty((points, 8))
    for k in range(points):
        if warm is not None:
            start = time.perf_counter()
            guess = warm[k].copy()
            mid = time.perf_counter()
            result = fk.solve(r[k], initial_guess=guess)
            end = time.perf_counter()
        else:
            start = time.perf_counter()
            guess = fk.initial_guess(r[k])
            mid = time.perf_counter()
            result = fk.solve(r[k], initial_guess=guess)
            end = time.perf_counter()
            begin = time.perf_counter()
            fk.solve(r[k])
            t_total.append(time.perf_counter() - begin)
        t_guess.append(mid - start)
        t_lm.append(end - mid)
        guesses[k] = guess
        iterations.append(int(result.iterations))
        positions.append(result.position)
        quaternions.append(result.quaternion)
        converged.append(bool(result.converged))
        residual.append(float(result.residual))
        bar.update()
    return _SingleSolves(t_guess, t_lm, t_total, np.array(iterations), np.array(positions),
                         np.array(quaternions), np.array(converged), residual, guesses)


def _batch_solves(fk: ForwardKinematics, r: np.ndarray,
                  warm: np.ndarray | None) -> _BatchSolves:
    """Every point in one call, five times, from the initializer's guesses (``warm`` None)
    or from the warm-start guesses, timed."""
    batch_times, batch_guess_times = [], []
    for _ in range(5):
        if warm is not None:
            start = time.perf_counter()
            batch = fk.solve(r, initial_guess=warm)
            batch_times.append(time.perf_counter() - start)
        else:
            start = time.perf_counter()
            fk.initial_guess(r)
            batch_guess_times.append(time.perf_counter() - start)
            start = time.perf_counter()
            batch = fk.solve(r)
            batch_times.append(time.perf_counter() - start)
    return _BatchSolves(batch_times, batch_guess_times, batch)


def _scipy_solves(scipy_solve: Callable[[np.ndarray, np.ndarray], np.ndarray], r: np.ndarray,
                  guesses: np.ndarray, p_true: np.ndarray, q_true: np.ndarray,
                  scipy_points: int) -> tuple[list[float], list[bool]]:
    """The first ``scipy_points`` points solved by scipy's LM from the same guesses: each
    solve's time and whether it landed on the true pose."""
    t_scipy, scipy_true = [], []
    for k in range(scipy_points):
        start = time.perf_counter()
        rho = scipy_solve(r[k], guesses[k])
        t_scipy.append(time.perf_counter() - start)
        sp, sq = pose_from_dual_quaternion(rho)
        ep, er = _pose_errors(sp, sq, p_true[k], q_true[k])
        scipy_true.append(bool(ep < TRUE_POSE_POSITION_M and er < TRUE_POSE_ROTATION_RAD))
    return t_scipy, scipy_true


def _initializer_summary(single: _SingleSolves, batch_solves: _BatchSolves,
                         t_scipy: list[float], scipy_true: list[bool], p_true: np.ndarray,
                         q_true: np.ndarray) -> dict[str, Any]:
    """One initializer's entry of the study (JSON-ready): times, iterations, shares on the
    true pose, errors, the batch's and scipy's."""
    points, scipy_points = len(p_true), len(t_scipy)
    t_guess, t_lm, t_total = single.t_guess, single.t_lm, single.t_total
    iterations, converged, residual = single.iterations, single.converged, single.residual
    e_pos, e_rot = _pose_errors(single.positions, single.quaternions, p_true, q_true)
    true_pose = converged & (e_pos < TRUE_POSE_POSITION_M) & (e_rot < TRUE_POSE_ROTATION_RAD)
    g_pos, g_quat = pose_from_dual_quaternion(single.guesses)
    ge_pos, ge_rot = _pose_errors(g_pos, g_quat, p_true, q_true)
    batch, batch_times = batch_solves.result, batch_solves.times
    batch_guess_times = batch_solves.guess_times
    b_pos, b_rot = _pose_errors(batch.position, batch.quaternion, p_true, q_true)
    batch_true = batch.converged & (b_pos < TRUE_POSE_POSITION_M) & (
        b_rot < TRUE_POSE_ROTATION_RAD)
    ok = converged
    return {
        "initial_guess_time": _stats(t_guess),
        "lm_time": _stats(t_lm),
        "single_solve_time": _stats(t_total) if t_total else None,
        "lm_iterations": {"median": float(np.median(iterations)),
                          "p95": float(np.percentile(iterations, 95)),
                          "max": int(iterations.max())},
        "converged_share": float(converged.mean()),
        "true_pose_share": float(true_pose.mean()),
        "max_leg_residual_m": float(np.max(residual)),
        "max_position_error_m": float(np.max(e_pos[ok])) if ok.any() else None,
        "max_rotation_error_deg": float(np.rad2deg(np.max(e_rot[ok]))) if ok.any() else None,
        "initial_guess_error": {
            "position_rms_mm": float(1e3 * np.sqrt(np.mean(ge_pos ** 2))),
            "position_max_mm": float(1e3 * np.max(ge_pos)),
            "rotation_rms_deg": float(np.rad2deg(np.sqrt(np.mean(ge_rot ** 2)))),
            "rotation_max_deg": float(np.rad2deg(np.max(ge_rot))),
        },
        "batch": {"points": points,
                  "total_ms_median": float(np.median(batch_times) * 1e3),
                  "initial_guess_ms_median": (float(np.median(batch_guess_times) * 1e3)
                                              if batch_guess_times else None),
                  "true_pose_share": float(batch_true.mean())},
        "scipy_lm": {"points": scipy_points, **_stats(t_scipy),
                     "true_pose_share": float(np.mean(scipy_true)),
                     "speedup_of_lm_median": float(np.median(t_scipy) / np.median(t_lm))},
        "_samples_us": {"guess": (np.array(t_guess) * 1e6).tolist(),
                        "lm": (np.array(t_lm) * 1e6).tolist()},
    }
