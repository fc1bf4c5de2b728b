"""``gsp-drake calibrate MEASUREMENTS.csv --out DIR`` (also ``calibrate fit ...``),
``calibrate plan`` and ``calibrate simulate``: kinematic calibration
(``gsp_drake.calibration.calibrate_measurements``, ``write_pose_plan``,
``write_simulated_measurements``)."""

import argparse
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
                        help="the instrument's position error, m per axis")
    parser.add_argument("--orientation-std", type=positive_float, default=None,
                        metavar="RAD", help="its orientation error, rad per axis (default: "
                        "--pose-std / the platform joints' RMS radius)")
    parser.add_argument("--reading-std", type=positive_float, default=None, metavar="M",
                        help="each leg reading's error, m")


def add_parser(sub: Subparsers) -> argparse.ArgumentParser:
    """Adds ``calibrate`` and its three sub-commands to the CLI's sub-commands."""
    calibrate = sub.add_parser(
        "calibrate", help="kinematic calibration from measured poses and leg readings",
        description="gsp-drake calibrate MEASUREMENTS.csv --out DIR [options] | calibrate "
        "plan --poses N --out poses.csv | calibrate simulate --truth TRUE.yaml --poses "
        "poses.csv --out MEAS.csv")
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
    fit.add_argument("--out", required=True, metavar="DIR")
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
    plan.add_argument("--poses", type=positive_int, required=True, metavar="N")
    plan.add_argument("--out", required=True, metavar="poses.csv")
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


def _add_simulate(commands: Subparsers) -> None:
    simulate = commands.add_parser("simulate", help="a measurement file of a known platform")
    simulate.add_argument("--truth", required=True, metavar="TRUE.yaml")
    simulate.add_argument("--poses", required=True, metavar="poses.csv")
    simulate.add_argument("--out", required=True, metavar="MEAS.csv")
    _noise_options(simulate)
    simulate.add_argument("--seed", type=non_negative_int, default=None,
                          help="of the noise (default 0)")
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

    written = write_simulated_measurements(args.out, truth=args.truth, poses=args.poses,
                                           **_noise(args), **given(seed=args.seed))
    noise = written.noise
    errors = "no noise" if noise is None else (
        f"noise: position {noise.position_std:g} m, orientation {noise.orientation_std:.3g} "
        f"rad per axis, readings {noise.reading_std:g} m (seed {written.seed})")
    print(f"wrote {args.out}: {len(written.measurements)} poses of the platform "
          f"{args.truth}, {errors}")
    return 0
