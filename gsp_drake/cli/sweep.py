"""``gsp-drake sweep SPEC --out DIR``: a parameter sweep or Monte Carlo study on Dask
(``gsp_drake.sweeps.sweep_study``)."""

import argparse

from gsp_drake.cli.common import (
    Subparsers,
    add_cluster_arguments,
    cluster_run,
    finish,
    given,
    positive_int,
    say,
)


def add_parser(sub: Subparsers) -> argparse.ArgumentParser:
    """Adds ``sweep`` to the CLI's sub-commands."""
    parser = sub.add_parser("sweep", help="a parameter sweep or Monte Carlo study on Dask")
    parser.add_argument("spec", help="a sweep spec (YAML), or a shipped one: robustness, "
                        "claim_step_rejection, claim_saturation, claim_effort")
    parser.add_argument("--out", required=True, metavar="DIR",
                        help="the study's folder (results.csv, plots); the same command "
                             "resumes it")
    add_cluster_arguments(parser)
    parser.add_argument("--max-runs", type=positive_int, default=None, metavar="N",
                        help="refuse a spec of more runs than N (default 100000)")
    parser.add_argument("--new", action="store_true",
                        help="start OUT over for this spec, moving another study's files to "
                             "OUT/previous-DATE/")
    return finish(parser, run)


def run(args: argparse.Namespace) -> int:
    """Runs (or resumes) the study and says how many runs ended how."""
    from gsp_drake.sweeps import sweep_study

    with cluster_run():  # the spec, the options and the folder are checked before any run
        result = sweep_study(spec=args.spec, out=args.out, workers=args.workers,
                             scheduler=args.scheduler, new=args.new, log=say(args),
                             **given(max_runs=args.max_runs,
                                     scheduler_timeout=args.scheduler_timeout))
    counts = result.counts
    print(f"wrote {result.results} ({sum(counts.values())} of {result.total} runs: "
          f"{counts['ok']} ok, {counts['diverged']} diverged, {counts['failed']} failed; "
          f"{result.ran} run now) and the plots beside it")
    return 0
