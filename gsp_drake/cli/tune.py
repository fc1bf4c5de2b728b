"""``gsp-drake tune``: a controller's parameters tuned on the battery with Optuna, its trials
on Dask (``gsp_drake.scoring.study.check_inputs``, ``opened`` and
``gsp_drake.scoring.tuning.run_study``: what ``gsp_drake.scoring.tuning.tune`` does, with the
refusals told from the run's failures)."""

import argparse
import contextlib

from gsp_drake.cli.common import Subparsers, add_cluster_arguments, finish, given, positive_int
from gsp_drake.errors import RunFailedError, refusing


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
    from gsp_drake.scoring.outputs import summary_text
    from gsp_drake.scoring.study import check_inputs, opened
    from gsp_drake.scoring.tuning import run_study
    from gsp_drake.sweeps.sweep import SchedulerError

    with refusing():
        plan = check_inputs(controller=args.controller, objective=args.objective,
                            trials=args.trials, out=args.out, workers=args.workers,
                            scheduler=args.scheduler, new=args.new,
                            **given(scheduler_timeout=args.scheduler_timeout))
    try:
        with contextlib.ExitStack() as stack:
            with refusing():  # the folder's lock and study, before any trial
                study = stack.enter_context(opened(plan))
            result = run_study(study, plan)
    except SchedulerError as error:
        raise RunFailedError(str(error)) from None
    print(summary_text(result))
    return 0
