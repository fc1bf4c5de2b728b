"""``gsp-drake cue MOTION.csv --out DIR``: a vehicle's motion through the cueing filter and the
closed loop, and what a driver perceives of it (``gsp_drake.cueing.cue``)."""

import argparse

from gsp_drake.cli.choices import controller_choices
from gsp_drake.cli.common import Subparsers, add_verbose_argument, finish, print_json
from gsp_drake.cueing.names import DEFAULT_CONTROLLER, MANOEUVRES


def add_parser(sub: Subparsers) -> argparse.ArgumentParser:
    """Adds ``cue MOTION.csv --out DIR [--controller C] [--cueing PARAMS.yaml] [--html]``."""
    parser = sub.add_parser(
        "cue", help="a vehicle's motion through the cueing filter and the closed loop, and "
        "what a driver perceives of it")
    parser.add_argument("motion", metavar="MOTION.csv",
                        help="header t,fx,fy,fz,wx,wy,wz (s; m/s², fz = +9.81 at rest; rad/s; "
                             f"head frame x forward, y left, z up), or a shipped manoeuvre: "
                             f"{', '.join(MANOEUVRES)}")
    parser.add_argument("--out", required=True, metavar="DIR",
                        help="the folder of cue.json, cue.npz and the figures")
    parser.add_argument("--controller", default=DEFAULT_CONTROLLER, metavar="CONTROLLER",
                        help=f"{controller_choices()} | package.module:Class (default: "
                             f"{DEFAULT_CONTROLLER}, the paper's proposed controller)")
    parser.add_argument("--cueing", metavar="PARAMS.yaml",
                        help="a YAML file of CueingParameters fields over the defaults (a "
                             "file holding e.g. the line 'translational_scale: 0.2'; default: "
                             "the defaults)")
    parser.add_argument("--html", action="store_true",
                        help="also write DIR/replay.html (the commanded pose as the ghost)")
    add_verbose_argument(parser, "perception errors, events and pose tracking")
    return finish(parser, run)


def run(args: argparse.Namespace) -> int:
    """Runs the cue; prints its summary and the files written (the perceived errors, events
    and pose tracking as JSON too with --verbose)."""
    from gsp_drake.cueing.report import cue, summary_text

    result = cue(args.motion, out=args.out, controller=args.controller, cueing=args.cueing,
                 html=args.html)
    if args.verbose:
        print_json({k: result.metrics[k] for k in ("status", "perceived", "events",
                                                   "pose_tracking")})
    print(summary_text(result))
    return 0
