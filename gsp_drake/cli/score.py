"""``gsp-drake score``: controllers scored on the paper's battery, on Dask
(``gsp_drake.scoring.score``)."""

import argparse

from gsp_drake.cli.common import (
    Subparsers,
    add_cluster_arguments,
    cluster_run,
    finish,
    given,
    say,
)


def add_parser(sub: Subparsers) -> argparse.ArgumentParser:
    """Adds ``score`` to the CLI's sub-commands."""
    parser = sub.add_parser("score", help="score controllers on the paper's battery (Dask)")
    parser.add_argument("--controller", action="append", required=True, metavar="CONTROLLER",
                        help="a shipped name or package.module:Class; repeat for several")
    parser.add_argument("--parameters", action="append", metavar="FILE",
                        help="a parameters YAML (as gsp-drake tune writes); repeatable "
                             "(default: each controller's own)")
    parser.add_argument("--scenario-text", metavar="YAML",
                        help="a YAML mapping written over every battery scenario, e.g. "
                             "'{drives: {kind: electric}}' (default: none)")
    parser.add_argument("--out", required=True, metavar="DIR",
                        help="the battery's folder (runs, scorecard.md/json/png); the same "
                             "command resumes it")
    add_cluster_arguments(parser)
    parser.add_argument("--html", action="store_true",
                        help="also write a Meshcat replay of each scored controller in Case 3")
    return finish(parser, run, controllers="--controller", parameter_files="--parameters",
                  overlay="--scenario-text")


def run(args: argparse.Namespace) -> int:
    """Runs (or resumes) the battery, writes the scorecard and prints it."""
    from gsp_drake.scoring import score

    command = "gsp-drake score " + " ".join(f"--controller {c}" for c in args.controller) + (
        f" --scenario-text '{args.scenario_text}'" if args.scenario_text else "")
    with cluster_run():
        result = score(controllers=args.controller, out=args.out,
                       parameter_files=args.parameters or [], overlay=args.scenario_text,
                       workers=args.workers, scheduler=args.scheduler, html=args.html,
                       command=command, log=say(args),
                       **given(scheduler_timeout=args.scheduler_timeout))
    print(result.markdown)
    print(f"[{result.seconds:.1f} s] wrote {', '.join(str(w) for w in result.written)}")
    return 0
