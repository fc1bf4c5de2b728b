"""``gsp-drake control``: the controller stack alone, stepped by each status over LCM
(``gsp_drake.hardware.programs.control``)."""

import argparse

from gsp_drake.cli.common import Subparsers, finish, given, positive_float, say, warn
from gsp_drake.cli.program_options import FLAGS, add_program_arguments, program_options


def add_parser(sub: Subparsers) -> argparse.ArgumentParser:
    """Adds ``control`` to the CLI's sub-commands."""
    parser = sub.add_parser(
        "control", help="the controller stack alone, stepped by each status over LCM")
    add_program_arguments(parser)
    parser.add_argument("--controller", default=None, metavar="CONTROLLER",
                        help="a shipped name or package.module:Class (default: the "
                             "scenario's, else finite_time_smc, the paper's proposed "
                             "controller)")
    parser.add_argument("--parameters", metavar="FILE",
                        help="the controller's parameters (a YAML, as gsp-drake tune writes; "
                             "default: the scenario's for it, else the controller's own)")
    parser.add_argument("--wait", type=positive_float, default=None, metavar="S",
                        help="wait up to S s for the station's first status (default 30)")
    return finish(parser, run, **FLAGS)


def run(args: argparse.Namespace) -> int:
    """Answers the station's statuses until it stops (its files written however it ends)."""
    from gsp_drake.hardware.programs import control

    control(args.scenario, out=args.out, controller=args.controller,
            parameters=args.parameters, warn=warn(args), say=say(args, prefix="gsp-drake: "),
            **program_options(args),
            **given(wait=args.wait))
    return 0
