"""``gsp-drake reproduce``: Cases 1-3 with all five controllers, and Case 4
(``gsp_drake.paper.reproduce``)."""

import argparse

from gsp_drake.cli.common import Subparsers, finish, given, positive_int


def add_parser(sub: Subparsers) -> argparse.ArgumentParser:
    """Adds ``reproduce`` to the CLI's sub-commands."""
    parser = sub.add_parser("reproduce", help="Cases 1-3 with all five controllers, and Case 4")
    parser.add_argument("--out", default="results", metavar="DIR",
                        help="the folder of metrics.json, tables, figures and the FK study "
                             "(default: results)")
    parser.add_argument("--fk-points", type=positive_int, default=None,
                        help="Case 4's random workspace poses (default 2000)")
    parser.add_argument("--html", action="store_true",
                        help="also write Meshcat replays of the proposed controller in Cases "
                             "2, 3")
    return finish(parser, run)


def run(args: argparse.Namespace) -> int:
    """Reproduces the paper into OUT, prints the FK table and the files written."""
    from gsp_drake.paper import fk_report
    from gsp_drake.paper.reproduction import reproduce

    done = reproduce(args.out, html=args.html, **given(fk_points=args.fk_points))
    print(fk_report.format_table(done.fk))
    print(f"[{done.seconds:6.1f} s] wrote {done.out}/metrics.json, tables.md, tables.csv, "
          "fig05..fig14 PNGs, fk_study.*")
    return 0
