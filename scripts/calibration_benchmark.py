"""Wall time of a 30-pose kinematic calibration (goal: at most 1 s here).

    python scripts/calibration_benchmark.py [--repeats 20]

The platform: Table 1 built with joint centres off by uniform ±2 mm and leg offsets ±1 mm
(seed 1), measured at 30 planned poses with a 10 µm tracker and 1 µm readings. Timed, in one
process after a warm-up (imports and the compiled FK kernels' load are not counted): the fit
(``calibration.calibrate`` on the 24 poses a 20 % hold-out leaves, and on all 30), the study
the command runs (fit, held-out FK validation, predicted pose error over 500 workspace poses),
the whole command in-process (reading the CSV, the study, writing calibrated.yaml, report.md
and calibration.png), and planning the 30 poses.
"""

import argparse
import contextlib
import io
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from gsp_drake import GspGeometry
from gsp_drake.calibration import files as calibration_files
from gsp_drake.calibration import model as calibration
from gsp_drake.calibration import plan as planning
from gsp_drake.calibration import report
from gsp_drake.cli import main as gsp_drake_main

GOAL_S = 1.0


def _times(function, repeats):
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        function()
        times.append(time.perf_counter() - start)
    return times


def _row(name, times):
    print(f"{name:<58} {1e3 * statistics.median(times):9.1f} {1e3 * min(times):9.1f} "
          f"{1e3 * max(times):9.1f}")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=20)
    args = parser.parse_args(argv)
    nominal = GspGeometry.default()
    truth = calibration.perturbed_geometry(nominal, np.random.default_rng(1))
    start = time.perf_counter()
    plan = planning.plan_poses(nominal, 30, np.random.default_rng(0))
    plan_s = time.perf_counter() - start
    noise = calibration.NoiseModel(
        10e-6, calibration.NoiseModel.default_orientation_std(10e-6, nominal), 1e-6)
    measured = calibration.simulate_measurements(truth, plan.positions, plan.quaternions,
                                                 noise=noise, rng=np.random.default_rng(7))
    fit, _ = report.split(len(measured), report.DEFAULT_HOLDOUT, 0)
    report.run_study(nominal, measured, noise=noise)  # warm-up
    result = calibration.calibrate(nominal, measured.subset(fit), noise=noise)
    print(f"30 planned poses (O1 {plan.observability_index:.4g}), tracker 10 µm, readings "
          f"1 µm; the fit: {result.iterations} LM iterations, {result.identifiability.rank}/42"
          " identifiable")
    print(f"{'':<58} {'median ms':>9} {'min ms':>9} {'max ms':>9}")
    fit_times = _times(lambda: calibration.calibrate(nominal, measured.subset(fit),
                                                     noise=noise), args.repeats)
    _row("fit, 24 poses (30 less the 20 % held out)", fit_times)
    _row("fit, all 30 poses", _times(lambda: calibration.calibrate(nominal, measured,
                                                                    noise=noise),
                                      args.repeats))
    _row("fit, 24 poses, no noise model", _times(
        lambda: calibration.calibrate(nominal, measured.subset(fit)), args.repeats))
    study_times = _times(lambda: report.run_study(nominal, measured, noise=noise),
                         args.repeats)
    _row("study: fit + held-out FK + workspace prediction", study_times)
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "meas.csv"
        calibration_files.write_measurements(path, measured)
        argv = ["calibrate", str(path), "--out", folder, "--pose-std", "1e-5",
                "--reading-std", "1e-6"]
        with contextlib.redirect_stdout(io.StringIO()):  # the command's summary lines
            command_times = _times(lambda: gsp_drake_main(argv), max(3, args.repeats // 5))
    _row("command in-process: CSV, study, yaml, report.md, png", command_times)
    _row("plan 30 poses of 3000 candidates (once)", [plan_s])
    median = statistics.median(fit_times)
    print(f"a 30-pose calibration's fit: {1e3 * median:.1f} ms median "
          f"({'within' if median <= GOAL_S else 'ABOVE'} the {GOAL_S:g} s goal); the whole "
          f"study {1e3 * statistics.median(study_times):.1f} ms")


if __name__ == "__main__":
    main()
