"""``gsp-drake calibrate MEASUREMENTS.csv --out DIR`` (also ``calibrate fit ...``),
``calibrate plan`` and ``calibrate simulate``: kinematic calibration
(``gsp_drake.calibration.calibrate_measurements``, ``write_pose_plan``,
``write_simulated_measurements``)."""

import argparse
import math
import time
from typing import Any

from gsp_drake.cli.common import (
    Subparsers,
    finish,
    fraction,
    given,
    non_negative_int,
    positive_float,
    positive_int,
)
from gsp_drake.errors import RunFailedError

FIT_COMMAND = "fit"  # the sub-command a measurement file stands for
COMMANDS = (FIT_COMMAND, "plan", "simulate")


def with_default_command(argv: list[str]) -> list[str]:
    """``argv`` (the words after ``gsp-drake``) with ``fit`` put before a measurement file
    that follows ``calibrate``: a first word that names no sub-command (nor is an option) is
    the ``fit`` sub-command's file (a file named like a sub-command: ``calibrate fit plan``
    or ``./plan``)."""
    if len(argv) > 1 and argv[0] == "calibrate" and argv[1] not in COMMANDS and \
            not argv[1].startswith("-"):
        return [argv[0], FIT_COMMAND, *argv[1:]]
    return argv


def _noise_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--pose-std", type=positive_float, default=None, metavar="M",
                        help="the instrument's position error, m per axis (default: none "
                        "stated: the fit is unweighted)")
    parser.add_argument("--orientation-std", type=positive_float, default=None,
                        metavar="RAD", help="its orientation error, rad per axis (default: "
                        "--pose-std / the platform joints' RMS radius)")
    parser.add_argument("--reading-std", type=positive_float, default=None, metavar="M",
                        help="each leg reading's error, m (default: none stated)")


def add_parser(sub: Subparsers) -> argparse.ArgumentParser:
    """Adds ``calibrate`` and its three sub-commands to the CLI's sub-commands."""
    calibrate = sub.add_parser(
        "calibrate", help="kinematic calibration from measured poses and leg readings",
        description="gsp-drake calibrate MEASUREMENTS.csv --out DIR [options] | calibrate "
        "plan --poses N --out poses.csv | calibrate simulate (--truth TRUE.yaml | "
        "--build-errors JOINT_M,OFFSET_M) --poses poses.csv --out MEAS.csv")
    commands = calibrate.add_subparsers(dest="calibrate_command", required=True,
                                        metavar="MEASUREMENTS.csv | plan | simulate")
    _add_fit(commands, calibrate.prog)
    _add_plan(commands)
    _add_simulate(commands)
    return calibrate


def _add_fit(commands: Subparsers, prog: str) -> None:
    fit = commands.add_parser(FIT_COMMAND, prog=prog,
                              help="identify the geometry from a measurement file "
                              "(the default: 'calibrate MEASUREMENTS.csv ...')")
    fit.add_argument("measurements", metavar="MEASUREMENTS.csv",
                     help="header t,x,y,z,qw,qx,qy,qz,r1,...,r6 (pose of P in B, SI)")
    fit.add_argument("--out", required=True, metavar="DIR",
                     help="the folder of calibrated.yaml, report.md and calibration.png")
    fit.add_argument("--geometry", default=None, metavar="NOMINAL.yaml",
                     help="the nominal geometry (default: Table 1)")
    _noise_options(fit)
    fit.add_argument("--holdout", type=fraction, default=None, metavar="SHARE",
                     help="share of the poses held out to validate (default 0.2)")
    fit.add_argument("--seed", type=non_negative_int, default=None,
                     help="of the held-out draw (default 0)")
    fit.add_argument("--tolerance", type=positive_float, default=None,
                     help="relative singular value below which a direction is unidentifiable "
                          "(default 1e-4)")
    finish(fit, run_fit)


def _add_plan(commands: Subparsers) -> None:
    plan = commands.add_parser("plan", help="plan N reachable poses of maximal "
                               "observability")
    plan.add_argument("--poses", type=positive_int, required=True, metavar="N",
                      help="how many poses to plan (at least 10)")
    plan.add_argument("--out", required=True, metavar="poses.csv",
                      help="the poses file to write (header t,x,y,z,qw,qx,qy,qz)")
    plan.add_argument("--geometry", default=None, metavar="FILE",
                      help="the nominal geometry (default: Table 1)")
    plan.add_argument("--seed", type=non_negative_int, default=None,
                      help="of the candidate poses (default 0)")
    plan.add_argument("--candidates", type=positive_int, default=None,
                      help="reachable candidate poses to choose from (default 3000)")
    plan.add_argument("--translation", type=positive_float, default=None, metavar="M",
                      help="candidates within ± this of home on each axis (default 0.25)")
    plan.add_argument("--rotation-deg", type=positive_float, default=None, metavar="DEG",
                      help="candidates' roll, pitch and yaw within ± this (default 25)")
    finish(plan, run_plan)


def build_errors(text: str) -> tuple[float, float]:
    """``JOINT_M,OFFSET_M``: two finite numbers >= 0 (m)."""
    parts = text.split(",")
    try:
        values = tuple(float(part) for part in parts)
    except ValueError:
        values = ()
    if len(values) != 2 or not all(math.isfinite(v) and v >= 0 for v in values):
        raise argparse.ArgumentTypeError(f"must be JOINT_M,OFFSET_M (two numbers >= 0, m), "
                                         f"got {text!r}")
    return values[0], values[1]


def _add_simulate(commands: Subparsers) -> None:
    simulate = commands.add_parser("simulate", help="a measurement file of a known platform")
    platform = simulate.add_mutually_exclusive_group(required=True)
    platform.add_argument("--truth", metavar="TRUE.yaml",
                          help="the measured platform's geometry file (default: none; "
                          "--build-errors draws one)")
    platform.add_argument("--build-errors", type=build_errors, default=None,
                          metavar="JOINT_M,OFFSET_M",
                          help="draw the platform instead: every joint centre coordinate "
                          "moved by uniform ± JOINT_M and every leg-reading offset ± OFFSET_M "
                          "(m) from --geometry; written to MEAS_truth.yaml beside --out "
                          "(default: --truth is given instead)")
    simulate.add_argument("--geometry", default=None, metavar="NOMINAL.yaml",
                          help="with --build-errors: the nominal geometry (default: Table 1)")
    simulate.add_argument("--poses", required=True, metavar="poses.csv",
                          help="the poses to measure at (calibrate plan writes them)")
    simulate.add_argument("--out", required=True, metavar="MEAS.csv",
                          help="the measurement file to write")
    _noise_options(simulate)
    simulate.add_argument("--seed", type=non_negative_int, default=None,
                          help="of the drawn platform, then the noise (default 0)")
    finish(simulate, run_simulate)


def _noise(args: argparse.Namespace) -> dict[str, Any]:
    return given(pose_std=args.pose_std, orientation_std=args.orientation_std,
                 reading_std=args.reading_std)


def run_fit(args: argparse.Namespace) -> int:
    """``calibrate MEASUREMENTS.csv``: fits, writes, prints the summary."""
    from gsp_drake.calibration.report import calibrate_measurements, summary_text

    try:
        study = calibrate_measurements(
            args.measurements, out=args.out, geometry=args.geometry, **_noise(args),
            **given(holdout=args.holdout, seed=args.seed, tolerance=args.tolerance))
    except RunFailedError as error:
        raise RunFailedError(f"calibrate: {error}") from None
    print(summary_text(study, args.out))
    return 0


def run_plan(args: argparse.Namespace) -> int:
    """``calibrate plan``: plans the poses, writes them, prints their observability."""
    from gsp_drake.calibration.report import write_pose_plan

    start = time.perf_counter()
    plan = write_pose_plan(args.out, poses=args.poses, geometry=args.geometry,
                           **given(seed=args.seed, candidates=args.candidates,
                                   translation=args.translation,
                                   rotation_deg=args.rotation_deg))
    print(f"planned {args.poses} poses of {plan.candidates} reachable candidates in "
          f"{time.perf_counter() - start:.2f} s: observability index O1 "
          f"{plan.observability_index:.4g}, condition number {plan.condition_number:.4g}")
    print(f"wrote {args.out}")
    return 0


def run_simulate(args: argparse.Namespace) -> int:
    """``calibrate simulate``: writes the measurement file and says with what noise."""
    from gsp_drake.calibration.report import write_simulated_measurements

    written = write_simulated_measurements(
        args.out, poses=args.poses, **_noise(args),
        **given(truth=args.truth, build_errors=args.build_errors, geometry=args.geometry,
                seed=args.seed))
    noise = written.noise
    errors = "no noise" if noise is None else (
        f"noise: position {noise.position_std:g} m, orientation {noise.orientation_std:.3g} "
        f"rad per axis, readings {noise.reading_std:g} m (seed {written.seed})")
    if written.truth_file is not None:
        joint, offset = args.build_errors
        print(f"wrote {written.truth_file}: the platform drawn with joint centres ± {joint:g} m "
              f"and reading offsets ± {offset:g} m from {args.geometry or 'Table 1'} (seed "
              f"{written.seed})")
    platform = args.truth or written.truth_file
    print(f"wrote {args.out}: {len(written.measurements)} poses of the platform "
          f"{platform}, {errors}")
    return 0
