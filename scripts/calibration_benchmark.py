"""Wall time of a kinematic calibration's fit, against scipy's ``least_squares`` with the same
analytic Jacobian and against the previous fit, in one run (goal: as fast as scipy's).

    python scripts/calibration_benchmark.py [--repeats 20]

The platform: Table 1 built with joint centres off by uniform ±2 mm and leg offsets ±1 mm
(seed 1), measured at 30, 40 and 50 planned poses with a 10 µm tracker and 1 µm readings
(seed 7). Timed, in one process after a warm-up (imports and the compiled kernels' load are
not counted), medians over ``--repeats``:

- the fit (``calibration.calibrate``: two Levenberg-Marquardt passes in the identifiable
  subspace, the whitening at the nominal then at the first solution, the SVD that names the
  unidentifiable directions, the covariance);
- the previous fit (``calibration.calibrate`` of commit 76138ee, read with git; skipped
  without it);
- scipy, the bare fit: ``scipy.optimize.least_squares(method="lm")`` on all 42 parameters
  with the analytic Jacobian (``residuals``, ``identification_jacobian``), whitened at the
  nominal, its default tolerances: one pass, no SVD, no covariance (the baseline the issue
  measured);
- scipy doing the fit's work: ``calibrate`` with its Levenberg-Marquardt replaced by
  ``least_squares(method="lm", x_scale="jac")`` on the same whitened residuals and
  subspace, tolerances 1e-15 (the same passes, SVD and covariance);

then the study the command runs (fit, held-out FK validation, predicted pose error over 500
workspace poses), the whole command in-process (reading the CSV, the study, writing
calibrated.yaml, report.md and calibration.png) and planning 30 poses.
"""

import argparse
import contextlib
import importlib.util
import io
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from functools import partial
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np
from scipy.optimize import least_squares

from gsp_drake import GspGeometry
from gsp_drake.calibration import files as calibration_files
from gsp_drake.calibration import model as calibration
from gsp_drake.calibration import plan as planning
from gsp_drake.calibration import report
from gsp_drake.cli import main as gsp_drake_main

PREVIOUS = "76138ee"  # the commit whose fit this one replaced
POSE_COUNTS = (30, 40, 50)


def _times(function: Callable[[], Any], repeats: int) -> list[float]:
    """Wall times (s) of ``repeats`` calls."""
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        function()
        times.append(time.perf_counter() - start)
    return times


def _median_ms(times: list[float]) -> float:
    return 1e3 * statistics.median(times)


def previous_model() -> ModuleType | None:
    """``gsp_drake/calibration/model.py`` of ``PREVIOUS`` as a module (None without git)."""
    root = Path(__file__).resolve().parents[1]
    try:
        source = subprocess.run(["git", "show", f"{PREVIOUS}:gsp_drake/calibration/model.py"],
                                cwd=root, capture_output=True, text=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        return None
    spec = importlib.util.spec_from_loader("previous_calibration_model", loader=None)
    assert spec is not None
    module = importlib.util.module_from_spec(spec)
    exec(compile(source, f"{PREVIOUS}:model.py", "exec"), module.__dict__)
    return module


def scipy_bare(nominal: GspGeometry, measured: calibration.Measurements,
               noise: calibration.NoiseModel) -> Any:
    """least_squares (lm) on all 42 parameters, the analytic Jacobian, whitened at the
    nominal, scipy's default tolerances."""
    theta0 = calibration.parameters_of(nominal)
    P, Q = measured.positions, measured.quaternions
    W = noise.whitening(theta0, P, Q)

    def fun(theta: np.ndarray) -> np.ndarray:
        return np.einsum("kij,kj->ki", W, calibration.residuals(theta, measured)).ravel()

    def jac(theta: np.ndarray) -> np.ndarray:
        G = calibration.identification_jacobian(theta, P, Q)
        return np.einsum("kij,kjp->kip", W, G).reshape(-1, calibration.PARAMETER_COUNT)

    return least_squares(fun, theta0, jac=jac, method="lm")


def scipy_levenberg_marquardt(theta0: np.ndarray, start: np.ndarray, basis: np.ndarray,
                              measurements: calibration.Measurements, R: np.ndarray,
                              W: np.ndarray | None, max_iterations: int
                              ) -> tuple[np.ndarray, int, bool]:
    """``calibration._levenberg_marquardt``'s work done by least_squares (lm): the same
    whitened residuals and Jacobian over θ = θ0 + basis z."""
    cache: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}

    def evaluate(z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        key = z.tobytes()
        if key not in cache:
            cache.clear()
            e, G = calibration._evaluate(theta0 + basis @ z, measurements, R, W)
            cache[key] = (e, G @ basis)
        return cache[key]

    fit = least_squares(lambda z: evaluate(z)[0], basis.T @ (start - theta0),
                        jac=lambda z: evaluate(z)[1], method="lm", x_scale="jac",
                        ftol=1e-15, xtol=1e-15, gtol=1e-15,
                        max_nfev=max_iterations * (basis.shape[1] + 1))
    return theta0 + basis @ fit.x, int(fit.njev or fit.nfev), bool(fit.status > 0)


def calibrate_with_scipy(nominal: GspGeometry, measured: calibration.Measurements,
                         noise: calibration.NoiseModel) -> calibration.Calibration:
    """``calibration.calibrate`` with scipy's Levenberg-Marquardt."""
    own = calibration._levenberg_marquardt
    calibration._levenberg_marquardt = scipy_levenberg_marquardt
    try:
        return calibration.calibrate(nominal, measured, noise=noise)
    finally:
        calibration._levenberg_marquardt = own


def fits(nominal: GspGeometry, truth: GspGeometry, noise: calibration.NoiseModel,
         repeats: int, previous: ModuleType | None) -> None:
    """The fit's table: per pose count, the medians (ms) and the largest parameter
    difference from the fit."""
    print(f"{'poses':>5} {'fit ms':>8} {'previous':>9} {'scipy bare':>11} "
          f"{'scipy, same work':>17}   iterations (fit / previous / scipy same work); "
          "largest |Δθ| from the fit (previous, scipy bare, scipy same work)")
    for count in POSE_COUNTS:
        plan = planning.plan_poses(nominal, count, np.random.default_rng(0))
        measured = calibration.simulate_measurements(truth, plan.positions, plan.quaternions,
                                                     noise=noise, rng=np.random.default_rng(7))
        runs: dict[str, Callable[[], Any]] = {
            "fit": partial(calibration.calibrate, nominal, measured, noise=noise),
            "bare": partial(scipy_bare, nominal, measured, noise),
            "same": partial(calibrate_with_scipy, nominal, measured, noise)}
        if previous is not None:
            old = previous.Measurements(measured.positions, measured.quaternions,
                                        measured.readings)
            runs["previous"] = partial(previous.calibrate, nominal, old, noise=noise)
        results = {name: run() for name, run in runs.items()}  # the warm-up
        times: dict[str, list[float]] = {name: [] for name in runs}
        for _ in range(repeats):  # interleaved: a busy spell of the host hits all alike
            for name, run in runs.items():
                times[name] += _times(run, 1)
        medians = {name: float("nan") for name in ("fit", "previous", "bare", "same")}
        medians.update({name: _median_ms(values) for name, values in times.items()})
        theta = results["fit"].theta
        gaps = [f"{np.abs(_theta_of(results[name]) - theta).max():.1e} m" if name in results
                else "-" for name in ("previous", "bare", "same")]
        iterations = [str(results[name].iterations) if name in results else "-"
                      for name in ("fit", "previous", "same")]
        print(f"{count:>5} {medians['fit']:>8.2f} {medians['previous']:>9.2f} "
              f"{medians['bare']:>11.2f} {medians['same']:>17.2f}   "
              f"{' / '.join(iterations)}; {', '.join(gaps)}")


def _theta_of(result: Any) -> np.ndarray:
    """The parameters of a fit (a Calibration's θ, a least_squares result's x)."""
    return result.theta if hasattr(result, "theta") else result.x


def main(argv: list[str] | None = None) -> None:
    """Prints the tables."""
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--repeats", type=int, default=20)
    args = parser.parse_args(argv)
    nominal = GspGeometry.default()
    truth = calibration.perturbed_geometry(nominal, np.random.default_rng(1))
    noise = calibration.NoiseModel(
        10e-6, calibration.NoiseModel.default_orientation_std(10e-6, nominal), 1e-6)
    previous = previous_model()
    if previous is None:
        print(f"(no git: the previous fit, of {PREVIOUS}, is not measured)", file=sys.stderr)
    fits(nominal, truth, noise, args.repeats, previous)
    start = time.perf_counter()
    plan = planning.plan_poses(nominal, 30, np.random.default_rng(0))
    plan_s = time.perf_counter() - start
    measured = calibration.simulate_measurements(truth, plan.positions, plan.quaternions,
                                                 noise=noise, rng=np.random.default_rng(7))
    report.run_study(nominal, measured, noise=noise)  # warm-up
    study_times = _times(lambda: report.run_study(nominal, measured, noise=noise),
                         args.repeats)
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "meas.csv"
        calibration_files.write_measurements(path, measured)
        argv = ["calibrate", str(path), "--out", folder, "--pose-std", "1e-5",
                "--reading-std", "1e-6"]
        with contextlib.redirect_stdout(io.StringIO()):  # the command's summary lines
            command_times = _times(lambda: gsp_drake_main(argv), max(3, args.repeats // 5))
    print(f"30 poses: the study (fit of 24 + held-out FK + workspace prediction) "
          f"{_median_ms(study_times):.1f} ms; the command in-process (CSV, study, yaml, "
          f"report.md, png) {_median_ms(command_times):.0f} ms; planning 30 poses of 3000 "
          f"candidates {plan_s * 1e3:.0f} ms (once)")


if __name__ == "__main__":
    main()
