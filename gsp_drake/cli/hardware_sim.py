"""``gsp-drake hardware-sim``: the station alone behind LCM, paced at real time
(``gsp_drake.hardware.programs.hardware_sim``)."""

import argparse

from gsp_drake.cli.common import Subparsers, finish, given, non_negative_float, say, warn
from gsp_drake.cli.program_options import FLAGS, add_program_arguments, program_options


def add_parser(sub: Subparsers) -> argparse.ArgumentParser:
    """Adds ``hardware-sim`` to the CLI's sub-commands."""
    parser = sub.add_parser(
        "hardware-sim", help="the station alone (plant, drives, sensors, faults) behind LCM, "
                             "paced at real time: what a real platform's driver is")
    add_program_arguments(parser)
    parser.add_argument("--wait-for-controller", type=non_negative_float, default=None,
                        metavar="S", help="wait up to S s for a controller to answer status 0 "
                        "before the run starts (0: start at once, holding until commands "
                        "come; default 30)")
    return finish(parser, run, **{**FLAGS, "wait": "--wait-for-controller"})


def run(args: argparse.Namespace) -> int:
    """Runs the station until it stops (its files written however it ends)."""
    from gsp_drake.hardware.programs import hardware_sim

    hardware_sim(args.scenario, out=args.out, warn=warn(args),
                 say=say(args, prefix="gsp-drake: "), **program_options(args),
                 **given(wait=args.wait_for_controller))
    return 0
