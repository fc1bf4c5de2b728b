"""``gsp-drake tune``: a controller's parameters searched with Optuna (seeded TPE) on the
scorecard's battery, its trials in parallel on the sweeps' Dask cluster.

The objective spec (YAML; every field is checked, and refused by name, before any trial: an
unknown field, metric or parameter, an empty range, low > high, min > max, a log range from
0, a bound the controller refuses -- alone, or with every point of the other ranges' bounds
and middles, as finite_time_smc's m/n are valid only together)::

    parameters:                     # the controller's numeric parameters to search
      kp: {low: 100.0, high: 20000.0, log: true}   # log: sample log-uniformly (low > 0)
      kd: {low: 1.0, high: 500.0}
      m: {low: 5, high: 9, step: 2}                # an int parameter is sampled as an int;
                                                   # step: a grid (not with log)
    minimize: {case2_effort_N2s: 1.0}              # battery metrics (battery.COLUMNS) with
                                                   # weights; a negative weight maximises
    log: false                      # minimise sum(weight * log10(metric)) instead
    constraints:                    # feasible when every bound holds
      case2_error_m: {max: 4.0e-5}
      case3_step100_error_m: {max: 1.0e-3}
    seed: 0                         # the sampler's seed
    startup_trials: 10              # TPE's random start (Optuna's default)

How it runs:

- A trial runs only the battery parts its metrics need (``battery.METRIC_PARTS``; each part as
  ``battery.PARTS`` defines it, with the trial's parameters over the controller's defaults),
  its runs sent to the Dask cluster with ``sweep.execute``; its metrics are the scorecard row
  (``battery.score_rows``). As many trials are in flight as the cluster has workers (Optuna's
  ask/tell, the constant liar on when more than one is): on one worker the trials are
  sequential, so one seed gives the same trials twice.
- A trial's parameters: the searched ones (an int parameter as an int, a per-leg one as one
  value for the six legs) over the controller's defaults; ``best.yaml`` holds the searched
  ones only.
- Trial states: COMPLETE (the objective's value; the constraints' violations, relative to
  their bound, set with ``Trial.set_constraint`` -- or ``constraints_func`` on an Optuna
  without it -- and kept in the user attrs); PRUNED when a run diverged or failed, the
  parameters were invalid, or ``log`` met a metric <= 0: no value is made up, the failure is
  named in the user attr ``failure``, and TPE ranks the trial among the bad ones (a FAIL it
  would ignore, and sample there again); FAIL for a trial that was interrupted (Ctrl-C, a kill,
  a lost scheduler). ``--trials N`` counts the COMPLETE and PRUNED trials of the study: the
  same command resumes an interrupted study up to N, a larger N extends it.
- The study is ``DIR/tune.db`` (Optuna's RDB storage on SQLite, study ``gsp-drake-tune``),
  bound to its controller, objective and battery parts (scenario, geometry, controller class
  and defaults, versions: each part's sweep digest), whose SHA-256 is a study user attr; another
  study in the same DIR is refused naming what differs, unless ``--new``, which moves the old
  files to ``DIR/previous-<date>/`` first (as a sweep's folder does). One writer holds DIR
  (``results_file.folder_lock``). A resumed study's sampler is seeded with (seed, trials so
  far), so that it does not draw its first trials again.
- Outputs, rewritten after every command: ``best.yaml`` (``controller`` + ``parameters`` of the
  best feasible COMPLETE trial, the format ``--controller C --parameters best.yaml`` reads; none
  when no trial is feasible, with a note), ``trials.csv``, ``optimization_history.png``,
  ``param_importances.png`` (fANOVA, seeded; needs two COMPLETE trials, else skipped with a
  note) and ``tune.json`` (the summary).
"""

import contextlib
import csv
import dataclasses
import datetime
import hashlib
import io
import itertools
import json
import math
import sys
import time
import typing
import warnings
from pathlib import Path

import numpy as np
import yaml

from gsp_drake import files
from gsp_drake.control.registry import resolve_controller
from gsp_drake.errors import one_line, shorten
from gsp_drake.scoring.battery import COLUMNS, METRIC_PARTS, PARTS, score_rows
from gsp_drake.sweeps.results_file import folder_lock
from gsp_drake.sweeps.spec import Sweep, build_sweep
from gsp_drake.sweeps.sweep import (
    DEFAULT_SCHEDULER_TIMEOUT_S,
    SchedulerError,
    SweepInterrupted,
    check_address,
    connect,
    execute,
)

OBJECTIVE_FIELDS = ("parameters", "minimize", "log", "constraints", "seed", "startup_trials")
RANGE_FIELDS = ("low", "high", "log", "step")
BOUNDS = ("max", "min")
METRICS = tuple(k for k in COLUMNS if k not in ("controller", "failed_runs"))
STUDY_NAME = "gsp-drake-tune"
STUDY_ATTR = "gsp_drake_tune"
DATABASE = "tune.db"


# ----------------------------------------------------------------------------- the objective
@dataclasses.dataclass(frozen=True)
class ParameterRange:
    """A searched parameter: [low, high], sampled log-uniformly if ``log``, on the grid
    low + k ``step`` if it has one, as an int if ``integer`` (the parameter's type is int)."""

    low: float
    high: float
    log: bool = False
    integer: bool = False
    step: float | None = None


@dataclasses.dataclass(frozen=True)
class Constraint:
    """``metric <= value`` (bound "max") or ``metric >= value`` ("min")."""

    metric: str
    bound: str
    value: float

    @property
    def key(self) -> str:
        return f"{self.metric}.{self.bound}"

    @property
    def label(self) -> str:
        return f"{self.metric} {'<=' if self.bound == 'max' else '>='} {self.value:g}"

    def violation(self, metric: float) -> float:
        """<= 0 where the bound holds; past it, the excess relative to the bound (so that
        bounds of different units weigh alike), absolute for a bound of 0."""
        excess = metric - self.value if self.bound == "max" else self.value - metric
        return excess / abs(self.value) if self.value else excess


@dataclasses.dataclass(frozen=True)
class Objective:
    """A checked objective spec for one controller."""

    controller: str
    parameters: dict[str, ParameterRange]
    minimize: dict[str, float]
    log: bool
    constraints: tuple[Constraint, ...]
    seed: int
    startup_trials: int
    path: Path | None = None

    @property
    def metrics(self) -> list[str]:
        """The metrics it reads: the objective's, then the constraints' (each once)."""
        return list(dict.fromkeys([*self.minimize, *(c.metric for c in self.constraints)]))

    @property
    def parts(self) -> list[str]:
        """The battery parts a trial runs (in the battery's order)."""
        needed = {METRIC_PARTS[m] for m in self.metrics}
        return [p for p in PARTS if p in needed]

    def resolved(self) -> dict:
        """What defines the objective (canonical, for the study's identity)."""
        return {"parameters": {k: dataclasses.asdict(v) for k, v in self.parameters.items()},
                "minimize": dict(self.minimize), "log": self.log,
                "constraints": [dataclasses.asdict(c) for c in self.constraints],
                "seed": self.seed, "startup_trials": self.startup_trials}

    def value(self, metrics: dict) -> float:
        """The minimised value (ValueError for ``log`` of a metric <= 0)."""
        total = 0.0
        for name, weight in self.minimize.items():
            metric = metrics[name]
            if self.log:
                if not metric > 0:
                    raise ValueError(f"log: log10 of {name} = {metric:g} is undefined")
                metric = math.log10(metric)
            total += weight * metric
        return total


def _number(value, where, *, integer=False):
    """A finite number of the spec (PyYAML reads ``1e-3``, without a dot, as text: taken)."""
    if isinstance(value, bool) or not isinstance(value, (int, float, str)):
        raise ValueError(f"{where} must be a number, got {shorten(repr(value))}")
    try:
        number = float(value)
    except ValueError:
        raise ValueError(f"{where} must be a number, got {shorten(repr(value))}") from None
    if not math.isfinite(number):
        raise ValueError(f"{where} must be finite, got {shorten(repr(value))}")
    if integer and not number.is_integer():
        raise ValueError(f"{where} must be an integer (an int parameter), got {value!r}")
    return number


def _mapping(value, where, what):
    if not isinstance(value, dict):
        raise ValueError(f"{where} must be a mapping of {what}, got {shorten(repr(value))}")
    return value


def _unknown(data, fields, where):
    unknown = sorted(str(k) for k in set(data) - set(fields))
    if unknown:
        raise ValueError(f"{where}: unknown field {shorten(unknown[0])!r} (fields: "
                         f"{', '.join(fields)})")


def _metric(name, where):
    if name not in METRICS:
        raise ValueError(f"{where}: unknown metric {shorten(str(name))!r} (metrics: "
                         f"{', '.join(METRICS)})")
    return name


def _tunable(controller):
    """Name -> whether it is an int, of the controller's numeric Context parameters (a
    per-leg one is searched as one value for the six legs)."""
    entry = resolve_controller(controller)
    if entry.parameters_type is None:
        return {}
    hints = entry.parameter_types()
    found = {}
    for field in entry.parameters_type.numeric_fields():
        kind = hints[field.name]
        options = typing.get_args(kind) or (kind,)
        if kind is int:
            found[field.name] = True
        elif float in options or int in options:
            found[field.name] = False
    return found


def _candidates(spec):
    middle = math.sqrt(spec.low * spec.high) if spec.log else (spec.low + spec.high) / 2
    if spec.step:
        middle = spec.low + spec.step * round((middle - spec.low) / spec.step)
    values = [spec.low, middle, spec.high]
    return [int(round(v)) for v in values] if spec.integer else values


def _check_bounds(entry, parameters, where):
    """Each bound is a value the controller takes: alone (the others at their defaults) or
    with some point of the other searched ranges (their bounds and middles), since parameters
    may be valid only together (finite_time_smc's m/n); ValueError naming the parameter."""
    for name, spec in parameters.items():
        others = {k: _candidates(v) for k, v in parameters.items() if k != name}
        for value in _candidates(spec)[::2]:
            try:
                entry.parameters(**{name: value})
                continue
            except ValueError as error:
                refusal = error
            for combo in itertools.product(*others.values()):
                try:
                    entry.parameters(**{name: value, **dict(zip(others, combo))})
                    break
                except ValueError:
                    pass
            else:
                raise ValueError(f"{where}: parameters.{name}: {refusal}") from None


def objective_from_data(data, controller: str, where: str = "objective") -> Objective:
    """A checked ``Objective`` of ``controller`` from a spec's data; ValueError naming the
    field and its value (the bounds are checked as the controller's parameters too)."""
    entry = resolve_controller(controller)
    data = _mapping(data, where, "the objective's fields")
    _unknown(data, OBJECTIVE_FIELDS, where)
    tunable = _tunable(controller)
    raw_parameters = data.get("parameters")
    if not raw_parameters:
        raise ValueError(f"{where}: parameters: none given (give e.g. "
                         f"'parameters: {{{next(iter(tunable), 'kp')}: {{low: 1.0, "
                         "high: 10.0}}}')")
    parameters = {}
    for name, spec in _mapping(raw_parameters, f"{where}: parameters", "ranges").items():
        at = f"{where}: parameters.{name}"
        if name not in tunable:
            known = ", ".join(tunable) or "none"
            raise ValueError(f"{at}: controller {controller!r} has no numeric parameter "
                             f"{shorten(str(name))!r} (its numeric parameters: {known})")
        spec = _mapping(spec, at, "low, high, log and step")
        _unknown(spec, RANGE_FIELDS, at)
        for bound in ("low", "high"):
            if bound not in spec:
                raise ValueError(f"{at}: {bound} is missing")
        integer = tunable[name]
        low = _number(spec["low"], f"{at}.low", integer=integer)
        high = _number(spec["high"], f"{at}.high", integer=integer)
        log = spec.get("log", False)
        if not isinstance(log, bool):
            raise ValueError(f"{at}.log must be true or false, got {shorten(repr(log))}")
        if low > high:
            raise ValueError(f"{at}: min > max (low {low:g} > high {high:g})")
        if low == high:
            raise ValueError(f"{at}: empty range (low = high = {low:g}): widen it, or leave "
                             "the parameter out (it keeps its default)")
        if log and low <= 0:
            raise ValueError(f"{at}: a log range needs low > 0, got low {low:g}")
        step = None
        if "step" in spec:
            step = _number(spec["step"], f"{at}.step", integer=integer)
            if step <= 0:
                raise ValueError(f"{at}.step must be positive, got {step:g}")
            if log:
                raise ValueError(f"{at}: a log range takes no step (Optuna samples either)")
            count = (high - low) / step
            if abs(count - round(count)) > 1e-9 * max(1.0, count):
                raise ValueError(f"{at}: high - low ({high - low:g}) is not a multiple of "
                                 f"step {step:g}")
        parameters[str(name)] = ParameterRange(low, high, log, integer, step)
    _check_bounds(entry, parameters, where)
    minimize = {}
    raw_minimize = data.get("minimize")
    if not raw_minimize:
        raise ValueError(f"{where}: minimize: no metric given (give e.g. "
                         "'minimize: {case2_error_m: 1.0}')")
    for name, weight in _mapping(raw_minimize, f"{where}: minimize",
                                 "metric: weight").items():
        _metric(name, f"{where}: minimize")
        weight = _number(weight, f"{where}: minimize.{name}")
        if weight == 0:
            raise ValueError(f"{where}: minimize.{name}: a weight of 0 (leave the metric out)")
        minimize[name] = weight
    log = data.get("log", False)
    if not isinstance(log, bool):
        raise ValueError(f"{where}: log must be true or false, got {shorten(repr(log))}")
    constraints = []
    for name, spec in _mapping(data.get("constraints") or {}, f"{where}: constraints",
                               "metric: {max: v} or {min: v}").items():
        at = f"{where}: constraints.{name}"
        _metric(name, f"{where}: constraints")
        spec = _mapping(spec, at, "max and/or min")
        _unknown(spec, BOUNDS, at)
        if not spec:
            raise ValueError(f"{at}: give max and/or min")
        bounds = {b: _number(spec[b], f"{at}.{b}") for b in BOUNDS if b in spec}
        if "max" in bounds and "min" in bounds and bounds["min"] > bounds["max"]:
            raise ValueError(f"{at}: min > max (min {bounds['min']:g} > max "
                             f"{bounds['max']:g})")
        constraints.extend(Constraint(str(name), b, v) for b, v in bounds.items())
    seed = data.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ValueError(f"{where}: seed must be an integer >= 0, got {shorten(repr(seed))}")
    startup = data.get("startup_trials", 10)
    if isinstance(startup, bool) or not isinstance(startup, int) or startup < 0:
        raise ValueError(f"{where}: startup_trials must be an integer >= 0, got "
                         f"{shorten(repr(startup))}")
    return Objective(controller, parameters, minimize, log, tuple(constraints), seed, startup)


def load_objective(path, controller: str) -> Objective:
    """Reads and checks an objective spec (YAML, aliases refused) for ``controller``."""
    data, _ = files.read_yaml(path, "objective spec")
    objective = objective_from_data(data, controller, f"objective spec {path}")
    return dataclasses.replace(objective, path=Path(path))


def _part_sweeps(controller, parts, parameters=None) -> dict[str, Sweep]:
    """The battery's sweeps of ``parts`` only, as ``battery.battery_sweeps`` builds all seven
    (a trial of Case 2 metrics builds one part, not seven: ~0.05 s instead of ~0.4 s)."""
    fixed = {controller: dict(parameters)} if parameters else None
    return {part: build_sweep({"scenario": PARTS[part][0], "controllers": [controller],
                               "grid": PARTS[part][1]}, Path(f"battery-{part}.yaml"),
                              parameters=fixed, allow_empty_grid=True)
            for part in parts}


def _digest(data) -> str:
    text = json.dumps(data, sort_keys=True, allow_nan=False, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def identity(objective: Objective, sweeps: dict[str, Sweep]) -> dict:
    """What defines a tuning study: the controller, the objective and the battery parts it
    runs (``sweeps``, of the default parameters: each part's digest covers the scenario, the
    geometry, the controller's class and defaults, the versions)."""
    return {"controller": objective.controller, "objective": objective.resolved(),
            "battery": {part: sweep.digest for part, sweep in sweeps.items()}}


# ----------------------------------------------------------------------------- the plan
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


def check_inputs(*, controller: str, objective, trials: int, out, workers: int | None = None,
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
        raise ValueError(f"--trials must be a positive integer, got {trials!r}")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int)
                                or workers < 1):
        raise ValueError(f"--workers must be a positive integer, got {workers!r}")
    if scheduler is not None:
        check_address(scheduler)
    if not (math.isfinite(scheduler_timeout) and scheduler_timeout > 0):
        raise ValueError(f"--scheduler-timeout must be positive, got {scheduler_timeout}")
    sweeps = _part_sweeps(objective.controller, objective.parts)  # each part checked once
    out = files.writable_folder(out)
    return TunePlan(objective, trials, out, identity(objective, sweeps),
                    sum(s.run_count for s in sweeps.values()), workers, scheduler,
                    scheduler_timeout, new)


def check_tune(args) -> TunePlan:
    """``check_inputs`` of the ``gsp-drake tune`` arguments."""
    return check_inputs(controller=args.controller, objective=args.objective,
                        trials=args.trials, out=args.out, workers=args.workers,
                        scheduler=args.scheduler, scheduler_timeout=args.scheduler_timeout,
                        new=args.new)


# ----------------------------------------------------------------------------- the study
class TuneInterrupted(SweepInterrupted):
    """A tuning stopped by Ctrl-C or SIGTERM: ``complete`` of ``total`` trials are in its
    study; the same command resumes."""

    def __init__(self, complete, total, database, signal_name):
        KeyboardInterrupt.__init__(self, f"{signal_name}: {complete} of {total} trials "
                                   f"complete in {database}; the same command resumes")
        self.complete, self.total, self.signal_name = complete, total, signal_name


@dataclasses.dataclass
class TuneResult:
    """What a tuning left: the folder, trial counts by state, the best feasible trial (or
    None), how many trials ran now and in how long, the files written and the notes."""

    out: Path
    counts: dict[str, int]
    evaluated: int
    best: dict | None
    ran: int
    seconds: float
    written: list[Path]
    notes: list[str]


@contextlib.contextmanager
def _quiet_optuna():
    import optuna

    previous = optuna.logging.get_verbosity()
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
            yield optuna
    finally:
        optuna.logging.set_verbosity(previous)


def _differences(old, new, prefix=""):
    if isinstance(old, dict) and isinstance(new, dict):
        for key in list(old) + [k for k in new if k not in old]:
            if key not in old or key not in new or old[key] != new[key]:
                return _differences(old.get(key, "(absent)"), new.get(key, "(absent)"),
                                    f"{prefix}{key}.")
    return prefix.rstrip("."), old, new


def _move_aside(folder, log):
    stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
    kept = folder / f"previous-{stamp}"
    kept.mkdir()
    for path in sorted(folder.iterdir()):
        if path.is_file() and not path.name.startswith("."):
            path.rename(kept / path.name)
    log(f"--new: the previous study's files are in {kept}")


def _storage(optuna, database):
    try:
        return optuna.storages.RDBStorage(f"sqlite:///{database.resolve()}")
    except Exception as error:  # sqlalchemy's DatabaseError, optuna's schema RuntimeError
        raise ValueError(f"{database}: not an Optuna study database ({type(error).__name__}: "
                         f"{one_line(error)}); use --new to start the folder over, or "
                         "another --out") from None


def _open_study(optuna, plan, log):
    """The folder's study (new, or resumed if it is this one); ValueError for another."""
    database = plan.out / DATABASE
    digest = _digest(plan.identity)
    if database.exists():
        storage = _storage(optuna, database)
        names = [s.study_name for s in storage.get_all_studies()]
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
            raise ValueError(f"{plan.out}: {database.name} {problem}; rerun with --new to "
                             "start the folder over (the old files are kept under "
                             "previous-<date>/), or use another --out")
        storage.engine.dispose()
        _move_aside(plan.out, log)
    storage = _storage(optuna, database)
    study = optuna.create_study(study_name=STUDY_NAME, storage=storage, direction="minimize")
    study.set_user_attr(STUDY_ATTR, {"sha256": digest, "identity": plan.identity})
    return study


def _evaluated(trial) -> bool:
    return trial.state.name in ("COMPLETE", "PRUNED")


def _sampler(optuna, objective, study, in_flight):
    """Seeded TPE; a resumed study's seed is (seed, trials so far), so that it draws anew."""
    so_far = len(study.trials)
    seed = objective.seed if not so_far else \
        int(np.random.SeedSequence([objective.seed, so_far]).generate_state(1)[0])
    options = {"seed": seed, "n_startup_trials": objective.startup_trials,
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

    trial: object
    parameters: dict
    started: float
    futures: dict = dataclasses.field(default_factory=dict)
    rows: dict = dataclasses.field(default_factory=dict)


def _suggest(trial, objective):
    values = {}
    for name, spec in objective.parameters.items():
        if spec.integer:
            values[name] = trial.suggest_int(name, int(spec.low), int(spec.high),
                                             step=int(spec.step or 1), log=spec.log)
        else:
            values[name] = trial.suggest_float(name, spec.low, spec.high, step=spec.step,
                                               log=spec.log)
    return values


def _finish(study, running, objective, *, failure=None, log=print):
    """Tells a trial whose runs are all back (or that could not start: ``failure``)."""
    from optuna.trial import TrialState

    trial = running.trial
    metrics = {}
    if failure is None:
        card = score_rows(objective.controller, running.rows)
        metrics = {m: card.row[m] for m in objective.metrics}
        if card.failures:
            first = card.failures[0]
            failure = (f"{len(card.failures)} run(s) not ok, the first in {first['part']}: "
                       f"{first['status']}: {first['message'] or 'no message'}")
        elif any(v is None for v in metrics.values()):
            failure = "no value for " + ", ".join(m for m, v in metrics.items() if v is None)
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
        log(f"trial {trial.number}: {_format(running.parameters)} -> pruned: {failure}")
        return
    violations = {c.key: c.violation(metrics[c.metric]) for c in objective.constraints}
    feasible = all(v <= 0 for v in violations.values())
    trial.set_user_attr("violations", violations)
    trial.set_user_attr("feasible", feasible)
    if hasattr(trial, "set_constraint"):
        for key, violation in violations.items():
            trial.set_constraint(key, violation)
    study.tell(trial, value)
    shown = ", ".join(f"{m} {v:.3g}" for m, v in metrics.items())
    log(f"trial {trial.number}: {_format(running.parameters)} -> {value:.4g} ({shown})"
        f"{'' if feasible else ', infeasible'}")


def _format(parameters):
    return " ".join(f"{k}={v:.4g}" for k, v in parameters.items())


def _run_trials(optuna, study, plan, client, log):
    """Runs trials until the study has ``plan.trials`` evaluated ones, as many in flight as
    the cluster has workers; returns how many ran."""
    from dask.distributed import as_completed
    from distributed.scheduler import KilledWorker

    objective = plan.objective
    evaluated = sum(_evaluated(t) for t in study.trials)
    in_flight = max(1, len(client.scheduler_info()["workers"]))
    study.sampler = _sampler(optuna, objective, study, in_flight)
    running, owner, pending, ran = {}, {}, as_completed(), 0

    def start():
        nonlocal evaluated, ran
        while len(running) < in_flight and evaluated + len(running) < plan.trials:
            trial = study.ask()
            item = _Running(trial, _suggest(trial, objective), time.perf_counter())
            try:
                sweeps = _part_sweeps(objective.controller, objective.parts, item.parameters)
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
def opened(plan: TunePlan, *, log=print):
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


def run_study(study, plan: TunePlan, *, log=print, client=None) -> TuneResult:
    """Runs the trials of an ``opened`` study up to ``plan.trials`` evaluated ones, then
    writes the outputs. ``client``: an existing Dask client to use (not closed)."""
    import optuna

    evaluated = sum(_evaluated(t) for t in study.trials)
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
            ran = _run_trials(optuna, study, plan, client, log)
    return write_outputs(study, plan, ran=ran, seconds=time.perf_counter() - start, log=log)


def run_plan(plan: TunePlan, *, log=print, client=None) -> TuneResult:
    """Runs (or resumes) a checked tuning into ``plan.out`` (``opened``, then ``run_study``)."""
    with opened(plan, log=log) as study:
        return run_study(study, plan, log=log, client=client)


def tune(controller: str, objective, out, *, trials: int, workers: int | None = None,
         scheduler: str | None = None, scheduler_timeout: float = DEFAULT_SCHEDULER_TIMEOUT_S,
         new: bool = False, log=print, client=None) -> TuneResult:
    """Checks the inputs, then runs (or resumes) the tuning of ``controller`` into ``out``;
    ``objective``: a spec path, its data or an ``Objective``."""
    plan = check_inputs(controller=controller, objective=objective, trials=trials, out=out,
                        workers=workers, scheduler=scheduler,
                        scheduler_timeout=scheduler_timeout, new=new)
    return run_plan(plan, log=log, client=client)


# ----------------------------------------------------------------------------- outputs
def trial_rows(study, objective: Objective) -> list[dict]:
    """trials.csv's rows: number, state, value, each parameter, each metric, each
    constraint's violation, feasible, failure, seconds (the trial's, from ask to tell) and
    run_seconds (its runs' simulation wall time, summed)."""
    rows = []
    for trial in study.trials:
        attrs = trial.user_attrs
        metrics = attrs.get("metrics", {})
        row = {"number": trial.number, "state": trial.state.name,
               "value": "" if trial.value is None else trial.value}
        row.update({f"param.{k}": trial.params.get(k, "") for k in objective.parameters})
        row.update({m: "" if metrics.get(m) is None else metrics[m]
                    for m in objective.metrics})
        violations = attrs.get("violations", {})
        row.update({f"violation.{c.key}": violations.get(c.key, "")
                    for c in objective.constraints})
        row["feasible"] = attrs.get("feasible", "") if trial.state.name == "COMPLETE" else ""
        row["failure"] = attrs.get("failure", "interrupted" if trial.state.name == "FAIL"
                                   else "")
        row["seconds"] = attrs.get("seconds", "")
        row["run_seconds"] = attrs.get("run_seconds", "")
        rows.append(row)
    return rows


def best_trial(study):
    """The feasible COMPLETE trial of least value (the first of equals), or None."""
    feasible = [t for t in study.trials if t.state.name == "COMPLETE"
                and t.user_attrs.get("feasible")]
    return min(feasible, key=lambda t: (t.value, t.number)) if feasible else None


def write_outputs(study, plan: TunePlan, *, ran=0, seconds=0.0, log=print) -> TuneResult:
    """best.yaml, trials.csv, the two plots and tune.json in ``plan.out``."""
    objective, out = plan.objective, plan.out
    written, notes = [], []
    rows = trial_rows(study, objective)
    buffer = io.StringIO()
    header = ["number", "state", "value", *(f"param.{k}" for k in objective.parameters),
              *objective.metrics, *(f"violation.{c.key}" for c in objective.constraints),
              "feasible", "failure", "seconds", "run_seconds"]
    writer = csv.DictWriter(buffer, fieldnames=header, lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    files.write_text(out / "trials.csv", buffer.getvalue())
    written.append(out / "trials.csv")
    best = best_trial(study)
    counts = {}
    for trial in study.trials:
        counts[trial.state.name] = counts.get(trial.state.name, 0) + 1
    best_summary = None
    if best is None:
        complete = counts.get("COMPLETE", 0)
        note = (f"no feasible trial among {complete} complete one(s)"
                + (f" ({', '.join(c.label for c in objective.constraints)} never held)"
                   if objective.constraints and complete else "")
                + ": best.yaml not written")
        notes.append(note)
        if (out / "best.yaml").exists():
            (out / "best.yaml").unlink()
    else:
        parameters = {k: (int(v) if objective.parameters[k].integer else float(v))
                      for k, v in best.params.items()}
        header_line = (f"# gsp-drake tune: trial {best.number} of {out / DATABASE}, value "
                       f"{best.value:.6g}\n")
        files.write_text(out / "best.yaml", header_line + yaml.safe_dump(
            {"controller": objective.controller, "parameters": parameters}, sort_keys=False))
        written.append(out / "best.yaml")
        best_summary = {"number": best.number, "value": best.value, "parameters": parameters,
                        "metrics": best.user_attrs.get("metrics", {}),
                        "violations": best.user_attrs.get("violations", {})}
    written += _plots(study, objective, out, notes)
    evaluated = sum(_evaluated(t) for t in study.trials)
    summary = {"controller": objective.controller,
               "objective": str(objective.path) if objective.path else None,
               "objective_resolved": objective.resolved(),
               "sha256": _digest(plan.identity), "parts": objective.parts,
               "trials_requested": plan.trials, "trials_evaluated": evaluated,
               "states": counts, "ran_now": ran, "seconds_now": round(seconds, 3),
               "trials_per_minute_now": round(60 * ran / seconds, 2) if ran and seconds
               else None,
               "best": best_summary, "notes": notes, "database": str(out / DATABASE)}
    files.write_json(out / "tune.json", summary)
    written.append(out / "tune.json")
    for note in notes:
        log(f"note: {note}")
    return TuneResult(out, counts, evaluated, best_summary, ran, seconds, written, notes)


def _plots(study, objective, out, notes):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import optuna
    from optuna.visualization import matplotlib as plots

    written = []
    complete = [t for t in study.trials if t.state.name == "COMPLETE"]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        if complete:
            ax = plots.plot_optimization_history(study, target_name=_target_name(objective))
            ax.set_title(f"Optimisation history: {objective.controller}")
            figure = ax.figure
            figure.set_size_inches(8, 4.5)
            if all(t.value > 0 for t in complete):
                ax.set_yscale("log")
            figure.tight_layout()
            files.save_figure(figure, out / "optimization_history.png", dpi=110)
            plt.close(figure)
            written.append(out / "optimization_history.png")
        else:
            notes.append("no complete trial: optimization_history.png not written")
        if len(complete) >= 2:
            evaluator = optuna.importance.FanovaImportanceEvaluator(seed=objective.seed)
            try:
                ax = plots.plot_param_importances(study, evaluator=evaluator)
                ax.set_title(f"Parameter importances (fANOVA): {objective.controller}")
            except (ValueError, RuntimeError, ZeroDivisionError) as error:
                notes.append(f"parameter importances not computed ({type(error).__name__}: "
                             f"{one_line(error)}): param_importances.png not written")
            else:
                figure = ax.figure
                figure.set_size_inches(7, 1.5 + 0.5 * len(objective.parameters))
                figure.tight_layout()
                files.save_figure(figure, out / "param_importances.png", dpi=110)
                plt.close(figure)
                written.append(out / "param_importances.png")
        else:
            notes.append(f"parameter importances need 2 complete trials, the study has "
                         f"{len(complete)}: param_importances.png not written")
    for name in ("optimization_history.png", "param_importances.png"):
        if out / name not in written and (out / name).exists():
            (out / name).unlink()  # an older command's: not this study's state
    return written


def _target_name(objective):
    terms = " + ".join(f"{w:g}·{'log10 ' if objective.log else ''}{m}"
                       for m, w in objective.minimize.items())
    return f"objective ({terms})"


# ----------------------------------------------------------------------------- the CLI
def add_tune_parser(subparsers, *, positive_int, positive_float, cluster_arguments):
    """The ``gsp-drake tune`` subparser (``positive_float``: the CLI's number type, which
    ``cluster_arguments`` already uses for --scheduler-timeout)."""
    del positive_float  # no option of tune's own takes a real number
    parser = subparsers.add_parser(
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
    cluster_arguments(parser)
    parser.add_argument("--new", action="store_true",
                        help="start DIR over for this objective, moving another study's "
                             "files to DIR/previous-DATE/")
    return parser


def tune_command(args, *, refusals, run_failed, terminated) -> None:
    """``gsp-drake tune``: every input checked first (``refusals``: the CLI's context that
    turns a ValueError into a one-line refusal, exit 2), then the trials; a lost scheduler
    raises ``run_failed`` (exit 1), an interruption exits 130 (143 for ``terminated``'s
    signal)."""
    with refusals():
        plan = check_tune(args)
    try:
        with contextlib.ExitStack() as stack:
            with refusals():  # the folder's lock and study, before any trial
                study = stack.enter_context(opened(plan))
            result = run_study(study, plan)
    except SchedulerError as error:
        raise run_failed(str(error)) from None
    except SweepInterrupted as stop:
        print(f"gsp-drake: {stop}", file=sys.stderr)
        raise SystemExit(143 if stop.signal_name == terminated.signal_name else 130) from None
    print(summary_text(result))


def summary_text(result: TuneResult) -> str:
    """The lines ``gsp-drake tune`` ends with."""
    states = ", ".join(f"{n} {s.lower()}" for s, n in sorted(result.counts.items()))
    lines = [f"{result.evaluated} trial(s) in the study ({states}); {result.ran} ran now in "
             f"{result.seconds:.1f} s"
             + (f" ({60 * result.ran / result.seconds:.1f} trials/min)"
                if result.ran and result.seconds else "")]
    if result.best is not None:
        lines.append(f"best: trial {result.best['number']}, value {result.best['value']:.6g}, "
                     f"{_format(result.best['parameters'])}")
    lines.append(f"wrote {', '.join(str(p) for p in result.written)}")
    return "\n".join(lines)
