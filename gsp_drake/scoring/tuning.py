"""``gsp-drake tune``: a controller's parameters searched with Optuna (seeded TPE) on the
scorecard's battery, its trials in parallel on the sweeps' Dask cluster: ``tune(...)``, the
entry a notebook calls.

The tuning is three modules: ``objective`` (the spec file: read, checked, its value from a
trial's results), ``study`` (the checked plan, the Optuna study's storage, its trials on the
cluster) and ``outputs`` (best.yaml, trials.csv, the plots, tune.json). ``trials`` counts the
COMPLETE and PRUNED trials of the study: the same call resumes an interrupted study up to
``trials``, a larger number extends it. A trial's parameters: the searched ones (an int
parameter as an int, a per-leg one as one value for the six legs) over the controller's
defaults; ``best.yaml`` holds the searched ones only.
"""

import contextlib
import os
import time
from typing import TYPE_CHECKING, Any

from gsp_drake.errors import refusing
from gsp_drake.scoring.objective import Objective
from gsp_drake.scoring.outputs import TuneResult, write_outputs
from gsp_drake.scoring.study import (
    DATABASE,
    Log,
    TunePlan,
    check_inputs,
    is_evaluated,
    opened,
    run_trials,
)
from gsp_drake.sweeps.sweep import (
    DEFAULT_SCHEDULER_TIMEOUT_S,
    connect,
)

if TYPE_CHECKING:
    import optuna


def run_study(study: "optuna.Study", plan: TunePlan, *, log: Log = print,
              client: Any = None) -> TuneResult:
    """Runs the trials of an ``opened`` study up to ``plan.trials`` evaluated ones, then
    writes the outputs. ``client``: an existing Dask client to use (not closed)."""
    import optuna

    evaluated = sum(is_evaluated(t) for t in study.trials)
    todo = max(0, plan.trials - evaluated)
    log(f"tune {plan.objective.controller} on {', '.join(plan.objective.parts)}: "
        f"{evaluated} trial(s) already in {plan.out / DATABASE}, {todo} to run")
    start = time.perf_counter()
    ran = 0
    if todo:
        with contextlib.ExitStack() as stack:
            if client is None:
                client, cluster = connect(workers=plan.workers, scheduler=plan.scheduler,
                                          timeout=plan.scheduler_timeout,
                                          runs=todo * plan.runs_per_trial, log=log)
                if cluster is not None:
                    stack.callback(cluster.close)
                stack.callback(client.close)
            ran = run_trials(optuna, study, plan, client, log)
    return write_outputs(study, plan, ran=ran, seconds=time.perf_counter() - start, log=log)


def run_plan(plan: TunePlan, *, log: Log = print, client: Any = None) -> TuneResult:
    """Runs (or resumes) a checked tuning into ``plan.out`` (``opened``, then ``run_study``)."""
    with opened(plan, log=log) as study:
        return run_study(study, plan, log=log, client=client)


def tune(controller: str, objective: "str | os.PathLike[str] | dict | Objective",
         out: "str | os.PathLike[str]", *, trials: int, workers: int | None = None,
         scheduler: str | None = None, scheduler_timeout: float = DEFAULT_SCHEDULER_TIMEOUT_S,
         new: bool = False, log: Log = print, client: Any = None) -> TuneResult:
    """Runs (or resumes) the tuning of ``controller`` into ``out``, what ``gsp-drake tune``
    calls; ``objective``: a spec path, its data or an ``Objective``; ``log``: where its
    progress lines go (a parameter in backticks, ```new```).

    Raises:
        InputError: an input refused before any trial (the controller, the objective, the
            counts, the cluster's options, the folder: unwritable, in use, or another study's
            without ``new``).
        SchedulerError: a ``RunFailedError``: the scheduler could not be reached, or the
            cluster was lost (the same call resumes).
        TuneInterrupted: Ctrl-C / SIGTERM (the same call resumes).
    """
    with refusing():
        plan = check_inputs(controller=controller, objective=objective, trials=trials,
                            out=out, workers=workers, scheduler=scheduler,
                            scheduler_timeout=scheduler_timeout, new=new)
    with contextlib.ExitStack() as stack:
        with refusing():  # the folder's lock and study, before any trial
            study = stack.enter_context(opened(plan, log=log))
        return run_study(study, plan, log=log, client=client)
