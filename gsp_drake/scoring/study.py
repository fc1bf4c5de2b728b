"""A tuning's Optuna study: the plan (every input checked before any trial), the study's
storage and identity, and its trials run on the sweeps' Dask cluster.

- A trial runs only the battery parts its metrics need (each part as ``battery.PARTS`` defines
  it, with the trial's parameters over the controller's defaults), its runs sent to the Dask
  cluster with ``sweep.execute``; its metrics are the scorecard row (``battery.score_rows``).
  As many trials are in flight as the cluster has workers (Optuna's ask/tell, the constant
  liar on when more than one is): on one worker the trials are sequential, so one seed gives
  the same trials twice.
- Trial states: COMPLETE (the objective's value; the constraints' violations, relative to
  their bound, set with ``Trial.set_constraint`` -- or ``constraints_func`` on an Optuna
  without it -- and kept in the user attrs); PRUNED when a run diverged or failed, the
  parameters were invalid, or ``log`` met a metric <= 0: no value is made up, the failure is
  named in the user attr ``failure``, and TPE ranks the trial among the bad ones (a FAIL it
  would ignore, and sample there again); FAIL for a trial that was interrupted (Ctrl-C, a kill,
  a lost scheduler).
- The study is ``DIR/tune.db`` (Optuna's RDB storage on SQLite, study ``gsp-drake-tune``),
  bound to its controller, objective and battery parts (scenario, geometry, controller class
  and defaults, versions: each part's sweep digest), whose SHA-256 is a study user attr; another
  study in the same DIR is refused naming what differs, unless ``new``, which moves the old
  files to ``DIR/previous-<date>/`` first (as a sweep's folder does). One writer holds DIR
  (``results_file.folder_lock``). A resumed study's sampler is seeded with (seed, trials so
  far), so that it does not draw its first trials again.
"""

import contextlib
import dataclasses
import datetime
import errno
import hashlib
import json
import math
import os
import time
import types
import typing
import warnings
from collections.abc import Callable, Iterable, Iterator, Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from gsp_drake import files
from gsp_drake.control.registry import resolve_controller
from gsp_drake.errors import one_line, shorten
from gsp_drake.scoring.battery import PARTS
from gsp_drake.scoring.objective import (
    Objective,
    load_objective,
    objective_from_data,
    trial_metrics,
)
from gsp_drake.sweeps.results_file import folder_lock
from gsp_drake.sweeps.spec import Sweep, build_sweep
from gsp_drake.sweeps.sweep import (
    DEFAULT_SCHEDULER_TIMEOUT_S,
    SchedulerError,
    SweepInterrupted,
    check_address,
    execute,
)

if TYPE_CHECKING:
    import optuna

# Where a tuning writes its progress lines (``print`` by default).
Log = Callable[[str], None]

STUDY_NAME = "gsp-drake-tune"
STUDY_ATTR = "gsp_drake_tune"
DATABASE = "tune.db"


# ----------------------------------------------------------------------------- the plan
def part_sweeps(controller: str, parts: Iterable[str],
                parameters: Mapping[str, Any] | None = None) -> dict[str, Sweep]:
    """The battery's sweeps of ``parts`` only, as ``battery.battery_sweeps`` builds all seven
    (a trial of Case 2 metrics builds one part, not seven: ~0.05 s instead of ~0.4 s)."""
    fixed = {controller: dict(parameters)} if parameters else None
    return {part: build_sweep({"scenario": PARTS[part][0], "controllers": [controller],
                               "grid": PARTS[part][1]}, Path(f"battery-{part}.yaml"),
                              parameters=fixed, allow_empty_grid=True)
            for part in parts}


def study_digest(data: object) -> str:
    """The SHA-256 of ``data`` as canonical JSON (a study's identity, kept in its attrs)."""
    text = json.dumps(data, sort_keys=True, allow_nan=False, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def identity(objective: Objective, sweeps: dict[str, Sweep]) -> dict:
    """What defines a tuning study: the controller, the objective and the battery parts it
    runs (``sweeps``, of the default parameters: each part's digest covers the scenario, the
    geometry, the controller's class and defaults, the versions)."""
    return {"controller": objective.controller, "objective": objective.resolved(),
            "battery": {part: sweep.digest for part, sweep in sweeps.items()}}


@dataclasses.dataclass
class TunePlan:
    """Every input of a tuning, checked: nothing has run yet."""

    objective: Objective
    trials: int
    out: Path
    identity: dict
    runs_per_trial: int
    workers: int | None = None
    scheduler: str | None = None
    scheduler_timeout: float = DEFAULT_SCHEDULER_TIMEOUT_S
    new: bool = False


def check_inputs(*, controller: str, objective: "str | os.PathLike[str] | dict | Objective",
                 trials: int, out: "str | os.PathLike[str]", workers: int | None = None,
                 scheduler: str | None = None,
                 scheduler_timeout: float = DEFAULT_SCHEDULER_TIMEOUT_S,
                 new: bool = False) -> TunePlan:
    """All of a tuning's input checked before any trial (ValueError naming what is wrong):
    the controller, the objective (a path, a mapping or an ``Objective``), the count, the
    cluster's options, the folder."""
    resolve_controller(controller)
    if isinstance(objective, Objective):
        if objective.controller != controller:
            raise ValueError(f"the objective is for {objective.controller!r}, not "
                             f"{controller!r}")
    elif isinstance(objective, dict):
        objective = objective_from_data(objective, controller)
    else:
        objective = load_objective(objective, controller)
    if isinstance(trials, bool) or not isinstance(trials, int) or trials < 1:
        raise ValueError(f"`trials` must be a positive integer, got {trials!r}")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int)
                                or workers < 1):
        raise ValueError(f"`workers` must be a positive integer, got {workers!r}")
    if scheduler is not None:
        check_address(scheduler)
    if not (math.isfinite(scheduler_timeout) and scheduler_timeout > 0):
        raise ValueError(f"`scheduler_timeout` must be positive, got {scheduler_timeout}")
    sweeps = part_sweeps(objective.controller, objective.parts)  # each part checked once
    folder = files.writable_folder(out)
    return TunePlan(objective, trials, folder, identity(objective, sweeps),
                    sum(s.run_count for s in sweeps.values()), workers, scheduler,
                    scheduler_timeout, new)


# ----------------------------------------------------------------------------- the study
class TuneInterrupted(SweepInterrupted):
    """A tuning stopped by Ctrl-C or SIGTERM: ``complete`` of ``total`` trials are in its
    study; the same command resumes."""

    def __init__(self, complete: int, total: int, database: Path, signal_name: str) -> None:
        KeyboardInterrupt.__init__(self, f"{signal_name}: {complete} of {total} trials "
                                   f"complete in {database}; the same command resumes")
        self.complete, self.total, self.signal_name = complete, total, signal_name


@contextlib.contextmanager
def _quiet_optuna() -> Iterator[types.ModuleType]:
    """Optuna, its logging down to warnings and its experimental warnings off meanwhile."""
    import optuna

    previous = optuna.logging.get_verbosity()
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
            yield optuna
    finally:
        optuna.logging.set_verbosity(previous)


def _differences(old: object, new: object, prefix: str = "") -> tuple[str, object, object]:
    """(the dotted path, there, here) of the first difference of two identities."""
    if isinstance(old, dict) and isinstance(new, dict):
        for key in list(old) + [k for k in new if k not in old]:
            if key not in old or key not in new or old[key] != new[key]:
                return _differences(old.get(key, "(absent)"), new.get(key, "(absent)"),
                                    f"{prefix}{key}.")
    return prefix.rstrip("."), old, new


def _move_aside(folder: Path, log: Log) -> None:
    """The folder's files moved to ``folder/previous-<date>/`` (a study started over)."""
    stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
    kept = folder / f"previous-{stamp}"
    kept.mkdir()
    for path in sorted(folder.iterdir()):
        if path.is_file() and not path.name.startswith("."):
            path.rename(kept / path.name)
    log(f"`new`: the previous study's files are in {kept}")


def disk_full(error: BaseException, database: Path) -> files.DiskFullError | None:
    """A full disk (or quota) met by SQLite (``SQLITE_FULL``: "database or disk is full",
    not an OSError) or by a file write, as the ``DiskFullError`` of ``database``; None for
    any other error."""
    if files.is_disk_full(error):
        return files.DiskFullError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(database))
    for cause in (error, error.__cause__, getattr(error, "orig", None)):
        if cause is not None and "database or disk is full" in str(cause):
            return files.DiskFullError(errno.ENOSPC, os.strerror(errno.ENOSPC),
                                       str(database))
    return None


def _storage(optuna: types.ModuleType, database: Path) -> "optuna.storages.RDBStorage":
    """The study database's storage; ValueError for a file that is not one,
    ``DiskFullError`` for a disk too full to open it."""
    try:
        return optuna.storages.RDBStorage(f"sqlite:///{database.resolve()}")
    except Exception as error:  # sqlalchemy's DatabaseError, optuna's schema RuntimeError
        full = disk_full(error, database)
        if full is not None:
            raise full from None
        raise ValueError(f"{database}: not an Optuna study database ({type(error).__name__}: "
                         f"{one_line(error)}); use `new` to start the folder over, or "
                         "another `out`") from None


def _create_study(optuna: types.ModuleType, database: Path, attr: dict[str, Any]
                  ) -> "optuna.Study":
    """A new study at ``database``, made whole beside it and moved in (``files.atomic_path``):
    a full disk or a kill while it is made leaves no ``tune.db`` (one cut short was refused
    as "not a gsp-drake tune study" once there was room again), and ``DiskFullError``."""
    try:
        with files.atomic_path(database) as temporary:
            storage = _storage(optuna, temporary)
            try:
                study = optuna.create_study(study_name=STUDY_NAME, storage=storage,
                                            direction="minimize")
                study.set_user_attr(STUDY_ATTR, attr)
            finally:
                storage.engine.dispose()
    except Exception as error:
        full = disk_full(error, database)
        if full is not None:
            raise full from None
        raise
    return optuna.load_study(study_name=STUDY_NAME, storage=_storage(optuna, database))


def _open_study(optuna: types.ModuleType, plan: TunePlan, log: Log) -> "optuna.Study":
    """The folder's study (new, or resumed if it is this one); ValueError for another."""
    database = plan.out / DATABASE
    digest = study_digest(plan.identity)
    if database.exists():
        storage = _storage(optuna, database)
        names = [s.study_name for s in storage.get_all_studies()]
        if not names:  # Optuna's tables and no study: a creation cut short (a full disk)
            storage.engine.dispose()
            log(f"note: {database} holds no study (its creation was cut short): made anew")
            return _create_study(optuna, database, {"sha256": digest,
                                                    "identity": plan.identity})
        if STUDY_NAME not in names:
            problem = "is not a gsp-drake tune study"
        else:
            study = optuna.load_study(study_name=STUDY_NAME, storage=storage)
            old = study.user_attrs.get(STUDY_ATTR, {})
            if old.get("sha256") == digest:
                return study
            path, was, now = _differences(old.get("identity", {}), plan.identity)
            problem = (f"holds another tuning study: {path or 'sha256'} differs (there "
                       f"{shorten(was)}, here {shorten(now)})")
        if not plan.new:
            raise ValueError(f"{plan.out}: {database.name} {problem}; rerun with `new` to "
                             "start the folder over (the old files are kept under "
                             "previous-<date>/), or use another `out`")
        storage.engine.dispose()
        _move_aside(plan.out, log)
    return _create_study(optuna, database, {"sha256": digest, "identity": plan.identity})


def is_evaluated(trial: "optuna.trial.FrozenTrial") -> bool:
    """Whether a trial counts towards the study's trials (COMPLETE or PRUNED)."""
    return trial.state.name in ("COMPLETE", "PRUNED")


def _sampler(optuna: types.ModuleType, objective: Objective, study: "optuna.Study",
             in_flight: int) -> "optuna.samplers.TPESampler":
    """Seeded TPE; a resumed study's seed is (seed, trials so far), so that it draws anew."""
    so_far = len(study.trials)
    seed = objective.seed if not so_far else \
        int(np.random.SeedSequence([objective.seed, so_far]).generate_state(1)[0])
    options: dict[str, Any] = {"seed": seed, "n_startup_trials": objective.startup_trials,
               "constant_liar": in_flight > 1}
    if not hasattr(optuna.trial.Trial, "set_constraint"):  # Optuna < 5: constraints_func
        keys = [c.key for c in objective.constraints]
        options["constraints_func"] = lambda t: [t.user_attrs["violations"][k] for k in keys] \
            if "violations" in t.user_attrs else []
    return optuna.samplers.TPESampler(**options)


@dataclasses.dataclass
class _Running:
    """A trial in flight: its runs' futures (key -> (future, part)) and the rows back so far,
    by part."""

    trial: "optuna.Trial"
    parameters: dict[str, float]
    started: float
    futures: dict[str, tuple[Any, str]] = dataclasses.field(default_factory=dict)
    rows: dict[str, list[dict]] = dataclasses.field(default_factory=dict)


def _suggest(trial: "optuna.Trial", objective: Objective) -> dict[str, float]:
    """A trial's searched parameters, drawn from their ranges."""
    values: dict[str, float] = {}
    for name, spec in objective.parameters.items():
        if spec.integer:
            values[name] = trial.suggest_int(name, int(spec.low), int(spec.high),
                                             step=int(spec.step or 1), log=spec.log)
        else:
            values[name] = trial.suggest_float(name, spec.low, spec.high, step=spec.step,
                                               log=spec.log)
    return values


def _finish(study: "optuna.Study", running: _Running, objective: Objective, *,
            failure: str | None = None, log: Log = print) -> None:
    """Tells a trial whose runs are all back (or that could not start: ``failure``)."""
    from optuna.trial import TrialState

    trial = running.trial
    metrics: dict[str, float | None] = {}
    if failure is None:
        metrics, failure = trial_metrics(objective, running.rows)
    trial.set_user_attr("metrics", metrics)
    trial.set_user_attr("seconds", round(time.perf_counter() - running.started, 3))
    walls = [r.get("sim_wall_time_s") for rows in running.rows.values() for r in rows]
    trial.set_user_attr("run_seconds", round(sum(w for w in walls if isinstance(w, float)), 3))
    value = None
    if failure is None:
        try:
            value = objective.value(metrics)
        except ValueError as error:
            failure = str(error)
    if failure is not None:
        trial.set_user_attr("failure", failure)
        study.tell(trial, state=TrialState.PRUNED)
        log(f"trial {trial.number}: {format_parameters(running.parameters)} -> pruned: {failure}")
        return
    values = typing.cast(dict[str, float], metrics)  # each has a value (not pruned)
    violations = {c.key: c.violation(values[c.metric]) for c in objective.constraints}
    feasible = all(v <= 0 for v in violations.values())
    trial.set_user_attr("violations", violations)
    trial.set_user_attr("feasible", feasible)
    if hasattr(trial, "set_constraint"):
        for key, violation in violations.items():
            trial.set_constraint(key, violation)
    study.tell(trial, value)
    shown = ", ".join(f"{m} {v:.3g}" for m, v in metrics.items())
    log(f"trial {trial.number}: {format_parameters(running.parameters)} -> {value:.4g} ({shown})"
        f"{'' if feasible else ', infeasible'}")


def format_parameters(parameters: Mapping[str, float]) -> str:
    """``k=v`` of each parameter, for the log and the summary."""
    return " ".join(f"{k}={v:.4g}" for k, v in parameters.items())


def run_trials(optuna: types.ModuleType, study: "optuna.Study", plan: TunePlan, client: Any,
               log: Log) -> int:
    """Runs trials until the study has ``plan.trials`` evaluated ones, as many in flight as
    the cluster has workers; returns how many ran."""
    from dask.distributed import as_completed
    from distributed.scheduler import KilledWorker

    objective = plan.objective
    evaluated = sum(is_evaluated(t) for t in study.trials)
    in_flight = max(1, len(client.scheduler_info()["workers"]))
    study.sampler = _sampler(optuna, objective, study, in_flight)
    running: dict[int, _Running] = {}
    owner: dict[str, int] = {}
    pending, ran = as_completed(), 0

    def start() -> None:
        """Asks for trials and sends their runs until the cluster's workers are busy."""
        nonlocal evaluated, ran
        while len(running) < in_flight and evaluated + len(running) < plan.trials:
            trial = study.ask()
            item = _Running(trial, _suggest(trial, objective), time.perf_counter())
            try:
                sweeps = part_sweeps(objective.controller, objective.parts, item.parameters)
            except ValueError as error:  # parameters the controller refuses together
                _finish(study, item, objective, failure=f"invalid parameters: {error}",
                        log=log)
                evaluated, ran = evaluated + 1, ran + 1
                continue
            running[trial.number] = item
            for part, sweep in sweeps.items():
                item.rows[part] = []
                for task in sweep.tasks():
                    future = client.submit(execute, task, scenario_text=sweep.scenario_text,
                                           pure=False)
                    item.futures[future.key] = (future, part)
                    owner[future.key] = trial.number
                    pending.add(future)

    try:
        start()
        for future in pending:
            item = running[owner.pop(future.key)]
            _, part = item.futures.pop(future.key)
            try:
                item.rows[part].append(future.result())
            except KilledWorker as error:  # a run that kills its worker: a failed run
                item.rows[part].append({"status": "failed",
                                        "message": f"KilledWorker: {one_line(error)}"})
            if not item.futures:
                del running[item.trial.number]
                _finish(study, item, objective, log=log)
                evaluated, ran = evaluated + 1, ran + 1
                start()
    except (KeyboardInterrupt, OSError, TimeoutError) as stop:
        for item in running.values():
            # Best effort: a trial left RUNNING (a lost cluster, a second Ctrl-C, a write cut
            # by the signal) is marked failed when the folder is opened again.
            with contextlib.suppress(Exception):
                client.cancel([f for f, _ in item.futures.values()])
            with contextlib.suppress(Exception):
                item.trial.set_user_attr("failure", "interrupted")
                study.tell(item.trial, state=optuna.trial.TrialState.FAIL)
        if isinstance(stop, KeyboardInterrupt):
            raise TuneInterrupted(evaluated, plan.trials, plan.out / DATABASE,
                                  getattr(stop, "signal_name", "interrupted")) from None
        raise SchedulerError(f"lost the Dask cluster ({type(stop).__name__}: "
                             f"{one_line(stop)}); {evaluated} of {plan.trials} trials "
                             f"complete in {plan.out / DATABASE}: the same command resumes") \
            from None
    return ran


@contextlib.contextmanager
def opened(plan: TunePlan, *, log: Log = print) -> Iterator["optuna.Study"]:
    """Holds ``plan.out`` (one writer) and yields its study: new, or resumed if it is this one
    (its interrupted trials marked failed). ValueError, before any trial, if the folder is in
    use or holds another study (unless ``plan.new``)."""
    with _quiet_optuna() as optuna, folder_lock(plan.out):
        study = _open_study(optuna, plan, log)
        stale = [t for t in study.trials if t.state.name in ("RUNNING", "WAITING")]
        for trial in stale:  # left by a killed process (this one holds the folder)
            study.tell(trial.number, state=optuna.trial.TrialState.FAIL)
        if stale:
            log(f"{len(stale)} interrupted trial(s) of {plan.out / DATABASE} marked failed")
        yield study


