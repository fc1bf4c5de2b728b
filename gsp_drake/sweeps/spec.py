"""A sweep spec, read once and checked before anything runs: its runs counted without
expanding them, produced lazily, each with an id that is a hash of everything that defines
the run.

A spec names a scenario, the controllers, a full-factorial grid over the scenario's own dotted
field names (``uncertainty.mass_scale``, ``disturbance.force``, ``time_step``, ``faults.*``,
...) and ``controller.<parameter>``, and optional seeded uniform samples on top of the grid.
A controller that lacks a ``controller.*`` key of the grid (or of the random ranges) runs once
for the values it has, not once per value it ignores.
"""

import copy
import dataclasses
import hashlib
import itertools
import json
import math
import types
import typing
from collections.abc import Iterator
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from pydrake.common.yaml import yaml_load_typed

from gsp_drake import files
from gsp_drake.control.registry import check_controller, registered_only, resolve_controller
from gsp_drake.errors import one_line, shorten
from gsp_drake.geometry import GspGeometry
from gsp_drake.resources import sweep_spec_dir
from gsp_drake.simulation.scenarios import ScenarioConfig, dump_scenario, load_scenario
from gsp_drake.simulation.scenarios import scenario_data as scenario_fields

DEFAULT_MAX_RUNS = 100_000
# Up to this many distinct combinations are each checked before any run; beyond it every
# value is checked alone and a combination that makes an invalid scenario is a failed row.
MAX_CHECKED_COMBINATIONS = 10_000
SPEC_FIELDS = ("scenario", "duration", "controllers", "grid", "random")


@dataclasses.dataclass
class RandomSpec:
    """Seeded uniform samples: ``samples`` draws of every key of ``ranges`` ([low, high]) for
    each grid point."""

    samples: int = 0
    seed: int = 0
    ranges: dict[str, list[float]] = dataclasses.field(default_factory=dict)


@dataclasses.dataclass
class SweepHead:
    """The spec's fields besides the grid (whose value types come from the keys)."""

    scenario: str = ""
    duration: float | None = None
    controllers: list[str] = dataclasses.field(default_factory=list)
    random: RandomSpec | None = None


@dataclasses.dataclass
class Task:
    """One run: its id (a SHA-256 of everything that defines it), the controller and the
    swept values it has."""

    run: str
    controller: str
    values: dict
    parameters: dict = dataclasses.field(default_factory=dict)  # fixed (under the values')


def versions() -> dict[str, str]:
    """The versions a result depends on: gsp-drake's and drake's."""
    found = {}
    for name in ("gsp-drake", "drake"):
        try:
            found[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            found[name] = "unknown"
    return found


def _digest(data: object) -> str:
    text = json.dumps(data, sort_keys=True, allow_nan=False, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


@dataclasses.dataclass
class Sweep:
    """A checked spec. ``resolved`` is everything that defines the study (the resolved
    scenario, the geometry, each controller's class and default parameters, the grid, the
    random draws, the versions): ``DIR/sweep.yaml`` keeps it and ``digest`` is its hash."""

    spec_path: Path
    scenario: ScenarioConfig
    scenario_text: str  # the scenario as YAML, sent to the workers
    geometry: GspGeometry
    controllers: list[str]
    grid: dict[str, list]
    ranges: dict[str, list[float]]
    samples: int
    seed: int
    resolved: dict
    digest: str
    counts: dict[str, int]  # runs per controller
    parameters: dict[str, dict] = dataclasses.field(default_factory=dict)  # fixed, per controller
    _scenario_json: str | None = dataclasses.field(default=None, repr=False, compare=False)

    @property
    def keys(self) -> list[str]:
        """The grid's keys, then the random ones."""
        return list(self.grid) + list(self.ranges)

    @property
    def grid_keys(self) -> list[str]:
        return list(self.grid)

    @property
    def run_count(self) -> int:
        return sum(self.counts.values())

    def _relevant(self, controller: str, key: str) -> bool:
        if not key.startswith("controller."):
            return True
        return key.split(".", 1)[1] in _parameter_names(controller)

    def _draws(self, controller: str) -> int:
        """How many random draws each grid point of ``controller`` takes."""
        if not self.samples or not any(self._relevant(controller, k) for k in self.ranges):
            return 1
        return self.samples

    def tasks(self) -> Iterator[Task]:
        """The runs, lazily: for each point of the scenario keys' grid, each random draw, each
        controller, each point of its own parameter keys (the same draws for every controller
        at a point: common random numbers)."""
        scenario_keys = [k for k in self.grid if not k.startswith("controller.")]
        mine = {c: [k for k in self.grid if k.startswith("controller.")
                    and self._relevant(c, k)] for c in self.controllers}
        draws = {c: self._draws(c) for c in self.controllers}
        for index, row in enumerate(itertools.product(*(self.grid[k]
                                                        for k in scenario_keys))):
            point = dict(zip(scenario_keys, row))
            for draw in range(max(draws.values())):
                drawn = {}
                if self.samples and self.ranges:
                    rng = np.random.default_rng([self.seed, index, draw])
                    drawn = {k: float(rng.uniform(b[0], b[1]))
                             for k, b in self.ranges.items()}
                for controller in self.controllers:
                    if draw >= draws[controller]:
                        continue
                    keys = mine[controller]
                    for combo in itertools.product(*(self.grid[k] for k in keys)):
                        values = {**point, **dict(zip(keys, combo)),
                                  **{k: v for k, v in drawn.items()
                                     if self._relevant(controller, k)}}
                        values = {k: values[k] for k in self.keys if k in values}
                        yield Task(self.run_id(controller, values), controller, values,
                                   self.parameters.get(controller, {}))

    def run_id(self, controller: str, values: dict) -> str:
        """The run's id: a SHA-256 of the resolved scenario (the base with ``values`` set;
        its contents, not its name), the geometry, the controller's class and full
        parameters, and the versions of gsp-drake and drake. Two specs that resolve to the
        same run give it the same id."""
        if self._scenario_json is None:
            self._scenario_json = json.dumps(self.resolved["scenario"])
        scenario = json.loads(self._scenario_json)
        for key, value in values.items():
            if key.startswith("controller."):
                continue
            *path, last = key.split(".")
            target = scenario
            for part in path:
                target = target[part]
            target[last] = value
        entry = self.resolved["controllers"][controller]
        return _digest({"scenario": scenario, "geometry": self.resolved["geometry"],
                        "versions": self.resolved["versions"], "controller": {
                            "class": entry["class"],
                            "parameters": {**entry["parameters"],
                                           **controller_values(values)}}})


def _parameter_names(controller: str) -> list[str]:
    return resolve_controller(controller).parameter_names()


def _field_type(key: str) -> Any:
    """The type of a dotted scenario field (``uncertainty.mass_scale``), or None."""
    schema = ScenarioConfig
    for part in key.split("."):
        if not dataclasses.is_dataclass(schema):
            return None
        hints = typing.get_type_hints(schema)
        if part not in hints or part == "name":
            return None
        schema = hints[part]
        args = [a for a in typing.get_args(schema) if a is not type(None)]
        if typing.get_origin(schema) in (typing.Union, types.UnionType) and len(args) == 1:
            schema = args[0]
    if dataclasses.is_dataclass(schema) or typing.get_origin(schema) is list and \
            dataclasses.is_dataclass(typing.get_args(schema)[0]):
        return None  # a whole section (e.g. trajectory): not a sweepable value
    return schema


def _controller_type(key: str, controllers: list[str]) -> Any:
    name = key.split(".", 1)[1]
    for controller in controllers:
        hints = resolve_controller(controller).parameter_types()
        if name in hints:
            kind = hints[name]
            return float if kind in (int, float) or \
                typing.get_origin(kind) in (typing.Union, types.UnionType) else kind
    return None


def _key_type(key: str, controllers: list[str], where: str) -> Any:
    if key.startswith("controller."):
        kind = _controller_type(key, controllers)
        if kind is None:
            raise ValueError(f"{where}: no chosen controller ({', '.join(controllers)}) has "
                             f"the parameter {key.split('.', 1)[1]!r}")
        return kind
    kind = _field_type(key)
    if kind is None:
        raise ValueError(f"{where}: unknown key {shorten(key)!r}: use a scenario field's "
                         "dotted name (e.g. uncertainty.mass_scale, disturbance.force, "
                         "time_step) or controller.<parameter>")
    return kind


def _typed_values(key: str, values: list, kind: Any, where: str) -> list:
    """``values`` read with yaml_load_typed as list[kind]: ValueError naming the key."""
    schema = dataclasses.make_dataclass(
        "Values", [("values", list[kind], dataclasses.field(default_factory=list))])
    try:
        loaded = yaml_load_typed(schema=schema, data=yaml.safe_dump({"values": values}))
    except (RuntimeError, TypeError, ValueError) as error:
        raise ValueError(f"{where}: {key} = {shorten(values)}: {one_line(error)}") from None
    return loaded.values


def apply_values(scenario: ScenarioConfig, values: dict[str, Any]) -> ScenarioConfig:
    """A copy of ``scenario`` with the scenario keys of ``values`` set (ValueError if they make
    it invalid)."""
    scenario = copy.deepcopy(scenario)
    for key, value in values.items():
        if key.startswith("controller."):
            continue
        *path, last = key.split(".")
        target = scenario
        for part in path:
            target = getattr(target, part)
        setattr(target, last, value)
    return scenario.validate()


def controller_values(values: dict[str, Any]) -> dict[str, Any]:
    """The controller's own parameters among a run's values (``controller.kp`` -> ``kp``)."""
    return {k.split(".", 1)[1]: v for k, v in values.items() if k.startswith("controller.")}


def spec_path(name_or_path: str | Path) -> Path:
    """A shipped spec by name (``robustness``, ...) or a YAML path."""
    path = Path(name_or_path)
    if path.suffix in (".yaml", ".yml"):
        return path
    shipped = sorted(p.stem for p in sweep_spec_dir().glob("*.yaml"))
    if str(name_or_path) not in shipped:
        raise ValueError(f"unknown sweep {shorten(str(name_or_path))!r}: give a YAML file or "
                         f"one of {shipped}")
    return sweep_spec_dir() / f"{name_or_path}.yaml"


def _count(lists: list[list]) -> int:
    return math.prod(len(v) for v in lists)


def load_sweep(path: str | Path, *, max_runs: int = DEFAULT_MAX_RUNS,
               parameters: dict[str, dict] | None = None,
               scenario_overlay: str | None = None) -> Sweep:
    """Reads and checks a spec once; ValueError naming what is wrong (nothing runs before).
    The number of runs is computed without expanding them and refused above ``max_runs``.
    ``parameters``: fixed parameters per controller (e.g. a tuned set), under the grid's;
    ``scenario_overlay``: a YAML mapping written over the spec's scenario."""
    path = spec_path(path)
    raw, _ = files.read_yaml(path, "sweep spec")
    return build_sweep(raw, path, max_runs=max_runs, parameters=parameters,
                       scenario_overlay=scenario_overlay)


def build_sweep(raw: object, path: str | Path, *, max_runs: int = DEFAULT_MAX_RUNS,
                parameters: dict[str, dict] | None = None, allow_empty_grid: bool = False,
                scenario_overlay: str | None = None) -> Sweep:
    """A checked ``Sweep`` from a spec's data (``path``: where it was read, for messages and
    relative scenario paths). ``allow_empty_grid``: a spec of no grid is one run per
    controller (the scorecard's battery); a user's spec must sweep something."""
    path = Path(path)
    where = f"sweep spec {path}"
    parameters = parameters or {}
    head, grid_raw = _read_head(raw, where)
    scenario = _base_scenario(head, path, scenario_overlay)
    _check_controllers(head.controllers, where)
    grid = _read_grid(grid_raw, head, where, max_runs=max_runs,
                      allow_empty_grid=allow_empty_grid)
    ranges, samples, seed = _read_random(head, grid, where)
    counts = _run_counts(head.controllers, grid, ranges, samples)
    total = sum(counts.values())
    if total > max_runs:
        each = ", ".join(f"{c}: {n:,}" for c, n in counts.items())
        raise ValueError(f"{where}: {total:,} runs ({each}) are more than `max_runs` "
                         f"{max_runs:,}; raise it with `max_runs` N if you mean it")
    _check_parameters(parameters, head.controllers, where)
    _check_values(scenario, head.controllers, grid, ranges, where, parameters)
    geometry = scenario.load_geometry()
    scenario_data = scenario_fields(scenario)
    # What defines the runs: the scenario's contents, not its name or description.
    defining = {k: v for k, v in scenario_data.items() if k not in ("name", "description")}
    resolved = {
        "versions": versions(),
        "scenario": defining,
        "geometry": geometry.to_dict(),
        "controllers": {c: _controller_identity(c, parameters.get(c, {}))
                        for c in head.controllers},
        "grid": grid,
        "random": {"samples": samples, "seed": seed, "ranges": ranges},
    }
    resolved = json.loads(json.dumps(resolved, allow_nan=False))  # plain, canonical types
    return Sweep(path, scenario, dump_scenario(scenario), geometry,
                 list(head.controllers), grid, ranges, samples, seed, resolved,
                 _digest(resolved), counts,
                 {c: dict(parameters.get(c, {})) for c in head.controllers})


def _read_head(raw: object, where: str) -> tuple[SweepHead, object]:
    """The spec's fields besides the grid, read typed, and the grid as written."""
    if not isinstance(raw, dict):
        raise ValueError(f"{where}: must be a mapping with scenario, controllers and grid")
    unknown = sorted(set(raw) - set(SPEC_FIELDS))
    if unknown:
        raise ValueError(f"{where}: unknown field {shorten(unknown[0])!r} (fields: "
                         f"{', '.join(SPEC_FIELDS)})")
    grid_raw = raw.get("grid") or {}
    head_raw = {k: v for k, v in raw.items() if k != "grid"}
    try:
        head = yaml_load_typed(schema=SweepHead, data=yaml.safe_dump(head_raw))
    except (RuntimeError, TypeError, ValueError) as error:
        raise ValueError(f"{where}: {one_line(error)}") from None
    if not head.scenario:
        raise ValueError(f"{where}: scenario is missing (a shipped name or a YAML path)")
    return head, grid_raw


def _base_scenario(head: SweepHead, path: Path, scenario_overlay: str | None
                   ) -> ScenarioConfig:
    """The spec's scenario (a YAML path relative to the spec's folder), the overlay written
    over it and the spec's duration set."""
    scenario_ref = head.scenario
    if scenario_ref.endswith((".yaml", ".yml")) and not Path(scenario_ref).is_absolute():
        scenario_ref = str(path.parent / scenario_ref)
    scenario = load_scenario(scenario_ref, overlay=scenario_overlay)
    if head.duration is not None:
        scenario.duration = head.duration
        scenario.validate()
    return scenario


def _check_controllers(controllers: list[str], where: str) -> None:
    """At least one controller, none twice, each one the workers can build."""
    if not controllers:
        raise ValueError(f"{where}: controllers is empty")
    if len(set(controllers)) != len(controllers):
        twice = next(c for c in controllers if controllers.count(c) > 1)
        raise ValueError(f"{where}: controller {twice!r} is listed twice")
    for controller in controllers:
        try:
            resolve_controller(controller)
        except ValueError as error:
            raise ValueError(f"{where}: {error}") from None
        if registered_only(controller):
            raise ValueError(f"{where}: controller {controller!r} is registered in this "
                             "process only (register_controller): the workers cannot see "
                             "it; give package.module:Class or an entry point")


def _read_grid(grid_raw: object, head: SweepHead, where: str, *, max_runs: int,
               allow_empty_grid: bool) -> dict[str, list]:
    """The grid's values, each key's read as its field's type, none listed twice."""
    if not isinstance(grid_raw, dict) or not grid_raw and not allow_empty_grid and not (
            head.random and head.random.samples):
        raise ValueError(f"{where}: the grid is empty (and there are no random samples)")
    grid = {}
    for key, values in grid_raw.items():
        if not isinstance(values, list) or not values:
            raise ValueError(f"{where}: grid {key} must be a non-empty list, got "
                             f"{shorten(values)}")
        if len(values) > max_runs:
            raise ValueError(f"{where}: grid {key} has {len(values)} values, more than "
                             f"`max_runs` {max_runs}")
        grid[key] = _typed_values(key, values, _key_type(key, head.controllers, where), where)
        seen = set()
        for value in grid[key]:
            text = json.dumps(value)
            if text in seen:
                raise ValueError(f"{where}: grid {key} lists {shorten(value)} twice")
            seen.add(text)
    return grid


def _read_random(head: SweepHead, grid: dict[str, list], where: str
                 ) -> tuple[dict[str, list[float]], int, int]:
    """The random samples' (ranges, samples, seed): ranges of number fields outside the
    grid; no ranges, no samples."""
    ranges, samples, seed = {}, 0, 0
    if head.random is not None:
        samples, seed = head.random.samples, head.random.seed
        if samples < 0:
            raise ValueError(f"{where}: random.samples must be >= 0")
        if seed < 0:
            raise ValueError(f"{where}: random.seed must be >= 0, got {seed}")
        for key, bounds in head.random.ranges.items():
            kind = _key_type(key, head.controllers, where)
            if kind not in (float, int) or len(bounds) != 2 or not bounds[0] <= bounds[1] \
                    or not all(math.isfinite(b) for b in bounds):
                raise ValueError(f"{where}: random.ranges {key} must be [low, high] of a "
                                 f"number field, got {shorten(bounds)}")
            if key in grid:
                raise ValueError(f"{where}: {key} is both in the grid and in random.ranges")
            ranges[key] = [float(b) for b in bounds]
        if not ranges:
            samples = 0
    return ranges, samples, seed


def _check_parameters(parameters: dict[str, dict], controllers: list[str],
                      where: str) -> None:
    """Fixed parameters only for the spec's controllers, and valid for each."""
    unknown = sorted(set(parameters) - set(controllers))
    if unknown:
        raise ValueError(f"{where}: parameters for {unknown[0]!r}, which is not among the "
                         f"controllers {controllers}")
    for controller, values in parameters.items():
        try:
            check_controller(controller, values)
        except ValueError as error:
            raise ValueError(f"{where}: {error}") from None


def _controller_identity(ref: str, fixed: dict[str, Any]) -> dict[str, Any]:
    """What defines a controller for a result: its class and its parameters (the defaults
    with the ``fixed`` ones over them)."""
    entry = resolve_controller(ref)
    # ControllerParameters is no dataclass itself; its subclasses (what p is) are.
    defaults = {} if (p := entry.default_parameters()) is None else dataclasses.asdict(
        typing.cast(Any, p))
    return {"class": f"{entry.build.__module__}:{entry.build.__qualname__}",
            "parameters": {**defaults, **fixed}}


def _run_counts(controllers: list[str], grid: dict[str, list],
                ranges: dict[str, list[float]], samples: int) -> dict[str, int]:
    """Runs per controller, from the spec alone (nothing expanded)."""
    scenario_points = _count([v for k, v in grid.items() if not k.startswith("controller.")])
    counts = {}
    for controller in controllers:
        names = _parameter_names(controller)

        def relevant(key: str, names: list[str] = names) -> bool:
            return not key.startswith("controller.") or key.split(".", 1)[1] in names

        own = _count([v for k, v in grid.items() if k.startswith("controller.")
                      and relevant(k)])
        draws = samples if samples and any(relevant(k) for k in ranges) else 1
        counts[controller] = scenario_points * own * draws
    return counts


def _check_values(scenario: ScenarioConfig, controllers: list[str], grid: dict[str, list],
                  ranges: dict[str, list[float]], where: str,
                  parameters: dict[str, dict]) -> None:
    """Every value (every combination, up to MAX_CHECKED_COMBINATIONS) makes a valid scenario
    and valid controller parameters; no LeafSystem is built (building one costs memory that
    pydrake never frees)."""
    def check(values: dict[str, Any], what: str) -> None:
        try:
            if what == "scenario":
                apply_values(scenario, values)
            else:
                check_controller(what, {**parameters.get(what, {}),
                                        **controller_values(values)})
        except ValueError as error:
            raise ValueError(f"{where}: run {shorten(values)}: {error}") from None

    def combinations(keys: list[str]) -> Iterator[dict[str, Any]]:
        lists = [grid[k] for k in keys]
        if _count(lists) <= MAX_CHECKED_COMBINATIONS:
            yield from (dict(zip(keys, combo)) for combo in itertools.product(*lists))
        else:  # each value alone; a bad combination becomes a failed row
            for key in keys:
                yield from ({key: value} for value in grid[key])

    scenario_keys = [k for k in grid if not k.startswith("controller.")]
    for values in combinations(scenario_keys):
        check(values, "scenario")
    for key, bounds in ranges.items():
        if not key.startswith("controller."):
            for bound in bounds:
                check({key: bound}, "scenario")
    for controller in controllers:
        names = _parameter_names(controller)
        own = [k for k in grid if k.startswith("controller.") and k.split(".", 1)[1] in names]
        for values in combinations(own):
            check(values, controller)
        for key, bounds in ranges.items():
            if key.startswith("controller.") and key.split(".", 1)[1] in names:
                for bound in bounds:
                    check({key: bound}, controller)
