"""``gsp-drake simulate``: one scenario with one controller, in this process or over LCM
(``gsp_drake.hardware.programs.simulate_scenario``)."""

import argparse

from gsp_drake.cli.common import (
    Subparsers,
    add_key_arguments,
    add_verbose_argument,
    finish,
    positive_float,
    print_json,
    warn,
)


def add_parser(sub: Subparsers) -> argparse.ArgumentParser:
    """Adds ``simulate`` to the CLI's sub-commands."""
    from gsp_drake.cli.choices import controller_choices, scenario_choices

    parser = sub.add_parser("simulate", help="run one scenario with one controller")
    parser.add_argument("--scenario", required=True, help=scenario_choices())
    parser.add_argument("--scenario-text", metavar="YAML",
                        help="a YAML mapping written over the scenario, e.g. "
                             "'{faults: {sensor_noise_std: 1e-4}}' (default: none)")
    parser.add_argument("--geometry", metavar="FILE",
                        help="the platform's geometry YAML (default: the scenario's, Table 1)")
    parser.add_argument("--controller", default=None, metavar="CONTROLLER",
                        help=f"{controller_choices()} | package.module:Class (a "
                             "LegController subclass); default: the scenario's, else "
                             "finite_time_smc, the paper's proposed controller (said so)")
    parser.add_argument("--parameters", metavar="FILE",
                        help="the controller's parameters (a YAML, as gsp-drake tune writes; "
                             "default: the scenario's for it, else the controller's own)")
    parser.add_argument("--out", default="results", metavar="DIR",
                        help="the folder of SCENARIO_CONTROLLER.json, .npz, .png "
                             "(default: results)")
    add_verbose_argument(parser, "metrics")
    parser.add_argument("--html", action="store_true",
                        help="also write OUT/replay.html, a self-contained Meshcat replay")
    parser.add_argument("--meshcat", action="store_true",
                        help="serve Meshcat during the run (prints the URL; paced at real "
                             "time)")
    parser.add_argument("--realtime", type=positive_float, default=None, metavar="RATE",
                        help="pace the run at RATE x real time (default: as fast as it "
                             "runs)")
    parser.add_argument("--over-lcm", action="store_true",
                        help="the station and the controller talk over LCM (memq://, in this "
                             "process): the path of hardware-sim and control; writes "
                             "timing.json")
    parser.add_argument("--lcm-url", default=None, metavar="URL",
                        help="with --over-lcm: the bus (default memq://, in this process; a "
                             "udpm:// URL sends every message through the host's sockets)")
    add_key_arguments(parser)
    return finish(parser, run, overlay="--scenario-text", key_file="--key")


def run(args: argparse.Namespace) -> int:
    """Runs the scenario, prints a summary of its metrics (all of them with --verbose) and
    the files written."""
    from gsp_drake.hardware.programs import simulate_scenario

    result = simulate_scenario(
        args.scenario, out=args.out, overlay=args.scenario_text, geometry=args.geometry,
        controller=args.controller, parameters=args.parameters, html=args.html,
        meshcat=args.meshcat, realtime=args.realtime, over_lcm=args.over_lcm,
        lcm_url=args.lcm_url, key_file=args.key, insecure=args.insecure, warn=warn(args))
    from gsp_drake.hardware.programs import simulation_summary

    if args.verbose:
        print_json(result.metrics)
    print(simulation_summary(result) + (" (the replay opens offline in a browser)"
                                        if args.html else ""))
    return 0
