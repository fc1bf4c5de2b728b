"""A tuning objective: the spec file read and checked, and its value computed from a trial's
battery results.

The objective spec (YAML; every field is checked, and refused by name, before any trial: an
unknown field, metric or parameter, an empty range, low > high, min > max, a log range from
0, a bound the controller refuses -- alone, or with every point of the other ranges' bounds
and middles, as finite_time_smc's m/n are valid only together)::

    parameters:                     # the controller's numeric parameters to search
      kp: {low: 100.0, high: 20000.0, log: true}   # log: sample log-uniformly (low > 0)
      kd: {low: 1.0, high: 500.0}
      m: {low: 5, high: 9, step: 2}                # an int parameter is sampled as an int;
                                                   # step: a grid (not with log)
    minimize: {case2_effort_N2s: 1.0}              # scorecard metrics (metrics.METRICS,
                                                   # the tunable ones) with weights; a
                                                   # negative weight maximises
    log: false                      # minimise sum(weight * log10(metric)) instead
    constraints:                    # feasible when every bound holds
      case2_error_m: {max: 4.0e-5}
      case3_step100_error_m: {max: 1.0e-3}
    seed: 0                         # the sampler's seed
    startup_trials: 10              # TPE's random start (Optuna's default)
"""

import dataclasses
import itertools
import math
import os
import typing
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from gsp_drake import files
from gsp_drake.control.registry import resolve_controller
from gsp_drake.errors import shorten
from gsp_drake.metrics import METRICS_BY_NAME, scorecard_metric
from gsp_drake.scoring.battery import PARTS, score_rows

OBJECTIVE_FIELDS = ("parameters", "minimize", "log", "constraints", "seed", "startup_trials")
RANGE_FIELDS = ("low", "high", "log", "step")
BOUNDS = ("max", "min")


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
        """Its name in the trial's attrs and trials.csv (``metric.bound``)."""
        return f"{self.metric}.{self.bound}"

    @property
    def label(self) -> str:
        """It as a reader writes it (``metric <= value``)."""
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
        needed = {METRICS_BY_NAME[m].part for m in self.metrics}
        return [p for p in PARTS if p in needed]

    def resolved(self) -> dict[str, Any]:
        """What defines the objective (canonical, for the study's identity)."""
        return {"parameters": {k: dataclasses.asdict(v) for k, v in self.parameters.items()},
                "minimize": dict(self.minimize), "log": self.log,
                "constraints": [dataclasses.asdict(c) for c in self.constraints],
                "seed": self.seed, "startup_trials": self.startup_trials}

    def value(self, metrics: Mapping[str, float | None]) -> float:
        """The minimised value (ValueError for ``log`` of a metric <= 0)."""
        total = 0.0
        for name, weight in self.minimize.items():
            metric = metrics[name]
            assert metric is not None  # a trial without a value is pruned before
            if self.log:
                if not metric > 0:
                    raise ValueError(f"log: log10 of {name} = {metric:g} is undefined")
                metric = math.log10(metric)
            total += weight * metric
        return total


def _number(value: object, where: str, *, integer: bool = False) -> float:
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


def _mapping(value: object, where: str, what: str) -> dict:
    """``value`` if it is a mapping, else ValueError naming what it should hold."""
    if not isinstance(value, dict):
        raise ValueError(f"{where} must be a mapping of {what}, got {shorten(repr(value))}")
    return value


def _unknown(data: dict, fields: Sequence[str], where: str) -> None:
    """ValueError naming the first field of ``data`` not among ``fields``."""
    unknown = sorted(str(k) for k in set(data) - set(fields))
    if unknown:
        raise ValueError(f"{where}: unknown field {shorten(unknown[0])!r} (fields: "
                         f"{', '.join(fields)})")


def _metric(name: object, where: str) -> str:
    """``name`` if it is a metric tuning may use (``metrics.METRICS``' tunable ones), else
    ValueError in one line."""
    try:
        return scorecard_metric(name, tunable=True).name
    except ValueError as error:
        raise ValueError(f"{where}: {error}") from None


def _tunable(controller: str) -> dict[str, bool]:
    """Name -> whether it is an int, of the controller's numeric Context parameters (a
    per-leg one is searched as one value for the six legs)."""
    entry = resolve_controller(controller)
    if entry.parameters_type is None:
        return {}
    hints = entry.parameter_types()
    found: dict[str, bool] = {}
    for field in entry.parameters_type.numeric_fields():
        kind = hints[field.name]
        options = typing.get_args(kind) or (kind,)
        if kind is int:
            found[field.name] = True
        elif float in options or int in options:
            found[field.name] = False
    return found


def _candidates(spec: ParameterRange) -> list[int] | list[float]:
    """A range's low bound, middle (on its grid) and high bound."""
    middle = math.sqrt(spec.low * spec.high) if spec.log else (spec.low + spec.high) / 2
    if spec.step:
        middle = spec.low + spec.step * round((middle - spec.low) / spec.step)
    values = [spec.low, middle, spec.high]
    return [int(round(v)) for v in values] if spec.integer else values


def _check_bounds(entry: Any, parameters: Mapping[str, ParameterRange], where: str) -> None:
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


def _parameter_range(spec: object, at: str, integer: bool) -> ParameterRange:
    """A checked range of one searched parameter (``at``: where it is, for the errors)."""
    spec = _mapping(spec, at, "low, high, log and step")
    _unknown(spec, RANGE_FIELDS, at)
    for bound in ("low", "high"):
        if bound not in spec:
            raise ValueError(f"{at}: {bound} is missing")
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
    return ParameterRange(low, high, log, integer, step)


def _parameters(data: dict, controller: str, where: str) -> dict[str, ParameterRange]:
    """The spec's ``parameters``: each a numeric parameter of the controller, with a checked
    range, its bounds values the controller takes."""
    entry = resolve_controller(controller)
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
        parameters[str(name)] = _parameter_range(spec, at, tunable[name])
    _check_bounds(entry, parameters, where)
    return parameters


def _minimize(data: dict, where: str) -> dict[str, float]:
    """The spec's ``minimize``: tunable metrics with non-zero weights."""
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
    return minimize


def _constraints(data: dict, where: str) -> tuple[Constraint, ...]:
    """The spec's ``constraints``: a max and/or a min of tunable metrics."""
    constraints: list[Constraint] = []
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
    return tuple(constraints)


def _count(data: dict, field: str, default: int, where: str) -> int:
    """An integer >= 0 of the spec (``seed``, ``startup_trials``)."""
    value = data.get(field, default)
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise ValueError(f"{where}: {field} must be an integer >= 0, got "
                         f"{shorten(repr(value))}")
    return value


def objective_from_data(data: object, controller: str, where: str = "objective") -> Objective:
    """A checked ``Objective`` of ``controller`` from a spec's data; ValueError naming the
    field and its value (the bounds are checked as the controller's parameters too)."""
    resolve_controller(controller)
    data = _mapping(data, where, "the objective's fields")
    _unknown(data, OBJECTIVE_FIELDS, where)
    parameters = _parameters(data, controller, where)
    minimize = _minimize(data, where)
    log = data.get("log", False)
    if not isinstance(log, bool):
        raise ValueError(f"{where}: log must be true or false, got {shorten(repr(log))}")
    constraints = _constraints(data, where)
    seed = _count(data, "seed", 0, where)
    startup = _count(data, "startup_trials", 10, where)
    return Objective(controller, parameters, minimize, log, constraints, seed, startup)


def load_objective(path: "str | os.PathLike[str]", controller: str) -> Objective:
    """Reads and checks an objective spec (YAML, aliases refused) for ``controller``."""
    data, _ = files.read_yaml(path, "objective spec")
    objective = objective_from_data(data, controller, f"objective spec {path}")
    return dataclasses.replace(objective, path=Path(path))



def trial_metrics(objective: Objective,
                  rows: dict[str, list[dict]]) -> tuple[dict[str, float | None], str | None]:
    """(the objective's metrics, the failure or None) of a trial from its battery result rows
    by part: a run not ok, or a metric without a value, is the trial's failure."""
    card = score_rows(objective.controller, rows)
    metrics = {m: card.row[m] for m in objective.metrics}
    failure = None
    if card.failures:
        first = card.failures[0]
        failure = (f"{len(card.failures)} run(s) not ok, the first in {first['part']}: "
                   f"{first['status']}: {first['message'] or 'no message'}")
    elif any(v is None for v in metrics.values()):
        failure = "no value for " + ", ".join(m for m, v in metrics.items() if v is None)
    return metrics, failure
