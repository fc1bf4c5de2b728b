"""``gsp-drake tune``: a controller's parameters tuned on the battery with Optuna, its trials
on Dask (``gsp_drake.scoring.tune``)."""

import argparse

from gsp_drake.cli.common import Subparsers, add_cluster_arguments, finish, given, positive_int, say


def add_parser(sub: Subparsers) -> argparse.ArgumentParser:
    """Adds ``tune`` to the CLI's sub-commands."""
    parser = sub.add_parser(
        "tune", help="tune a controller's parameters on the battery (Optuna TPE, Dask)")
    parser.add_argument("--controller", required=True, metavar="CONTROLLER",
                        help="a shipped name or package.module:Class")
    parser.add_argument("--objective", required=True, metavar="SPEC.yaml",
                        help="the objective spec: parameters (ranges), minimize (metrics "
                             "with weights), constraints, seed")
    parser.add_argument("--trials", type=positive_int, required=True, metavar="N",
                        help="trials in the study in all: the same command resumes up to N")
    parser.add_argument("--out", required=True, metavar="DIR",
                        help="the study (tune.db), best.yaml, trials.csv, plots, tune.json")
    add_cluster_arguments(parser)
    parser.add_argument("--new", action="store_true",
                        help="start DIR over for this objective, moving another study's "
                             "files to DIR/previous-DATE/")
    return finish(parser, run)


def run(args: argparse.Namespace) -> int:
    """Every input checked first (one line, exit 2), then the trials; a lost scheduler is
    one line, exit 1 (an interruption: ``main`` says what completed, exit 130 / 143)."""
    from gsp_drake.scoring import tune
    from gsp_drake.scoring.outputs import summary_text

    result = tune(controller=args.controller, objective=args.objective, out=args.out,
                  trials=args.trials, workers=args.workers, scheduler=args.scheduler,
                  new=args.new, log=say(args), **given(scheduler_timeout=args.scheduler_timeout))
    print(summary_text(result))
    return 0
