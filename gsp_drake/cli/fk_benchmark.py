"""``gsp-drake fk-benchmark``: Case 4, the forward-kinematics study
(``gsp_drake.paper.fk_benchmark``)."""

import argparse
from pathlib import Path

from gsp_drake.cli.common import Subparsers, finish, given, positive_int


def add_parser(sub: Subparsers) -> argparse.ArgumentParser:
    """Adds ``fk-benchmark`` to the CLI's sub-commands."""
    parser = sub.add_parser("fk-benchmark", help="Case 4: the forward-kinematics study")
    parser.add_argument("--points", type=positive_int, default=None,
                        help="random workspace poses (default 2000)")
    parser.add_argument("--scipy-points", type=positive_int, default=None,
                        help="how many of the points to also solve with scipy (default: all)")
    parser.add_argument("--seed", type=int, default=None, help="of the poses (default 1)")
    parser.add_argument("--out", default="results", metavar="DIR",
                        help="the folder of fk_study.json, .png, .txt (default: results)")
    return finish(parser, run)


def run(args: argparse.Namespace) -> int:
    """Runs the study, prints its table and the files written."""
    from gsp_drake.paper import fk_report
    from gsp_drake.paper.reproduction import fk_benchmark

    study = fk_benchmark(args.out, **given(points=args.points, seed=args.seed,
                                           scipy_points=args.scipy_points))
    out = Path(args.out)
    print(fk_report.format_table(study))
    print(f"wrote {out / 'fk_study.json'}, {out / 'fk_study.png'}, {out / 'fk_study.txt'}")
    return 0
