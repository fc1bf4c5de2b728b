"""Sweeps and Monte Carlo studies on Dask distributed (``gsp-drake sweep SPEC.yaml``).

A spec names a scenario, the controllers, a full-factorial grid over the scenario's own dotted
field names (``uncertainty.mass_scale``, ``disturbance.force``, ``time_step``, ``faults.*``,
...) and ``controller.<parameter>``, and optional seeded uniform samples on top of the grid.
Each run is a task on a Dask cluster (a local one by default); each worker builds one
closed-loop Diagram per (scenario, controller, structural values) and reruns it with a new
Context for the values a Context holds (mass scale, disturbance magnitudes, controller
parameters), so its memory stays bounded. Every finished run is appended to
``results.csv`` at once; the same command again skips the runs already there.
"""

import copy
import csv
import dataclasses
import hashlib
import itertools
import json
import math
import os
import sys
import types
import typing
from pathlib import Path

import numpy as np
import yaml
from pydrake.common.yaml import yaml_load_typed
from tqdm import tqdm

from gsp_drake.control.registry import controller_entry, make_controller
from gsp_drake.errors import one_line
from gsp_drake.resources import sweep_spec_dir
from gsp_drake.simulation.closed_loop import build_closed_loop, simulate
from gsp_drake.simulation.scenarios import ScenarioConfig, load_scenario
from gsp_drake.study.cases import run_metrics

# Scenario values a Context holds: changing them needs a new Context, not a new Diagram.
CONTEXT_KEYS = ("uncertainty.mass_scale", "disturbance.force", "disturbance.torque",
                "disturbance.step_force", "disturbance.step_torque")
METRICS = ("average_tracking_error_m", "convergence_time_steps", "control_effort_N2s",
           "force_total_variation_N", "peak_tracking_error_final_1s_m",
           "max_loop_closure_violation_m", "max_fk_position_error_m", "sim_wall_time_s",
           "simulated_time_s")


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
    """One run: a stable id from its parameters, the controller and the swept values."""

    run: str
    controller: str
    values: dict


@dataclasses.dataclass
class Sweep:
    spec_path: Path
    scenario: ScenarioConfig
    scenario_text: str  # the scenario as YAML, sent to the workers
    controllers: list[str]
    keys: list[str]  # the grid's keys, then the random ones
    grid_keys: list[str]
    tasks: list[Task]


def _field_type(key):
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


def _controller_type(key, controllers):
    name = key.split(".", 1)[1]
    types_found = []
    for controller in controllers:
        hints = typing.get_type_hints(controller_entry(controller).parameters_type)
        if name in hints:
            kind = hints[name]
            types_found.append(float if kind in (int, float) or
                               typing.get_origin(kind) in (typing.Union, types.UnionType)
                               else kind)
    return types_found[0] if types_found else None


def _typed_values(key, values, kind, where):
    """``values`` read with yaml_load_typed as list[kind]: ValueError naming the key."""
    schema = dataclasses.make_dataclass(
        "Values", [("values", list[kind], dataclasses.field(default_factory=list))])
    try:
        loaded = yaml_load_typed(schema=schema, data=yaml.safe_dump({"values": values}))
    except (RuntimeError, TypeError, ValueError) as error:
        raise ValueError(f"{where}: {key} = {values!r}: {one_line(error)}") from None
    return loaded.values


def _run_id(scenario_name, duration, controller, values):
    text = json.dumps({"scenario": scenario_name, "duration": duration,
                       "controller": controller, "values": values}, sort_keys=True)
    return hashlib.sha1(text.encode()).hexdigest()[:12]


def apply_values(scenario, values):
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


def spec_path(name_or_path):
    """A shipped spec by name (``robustness``, ...) or a YAML path."""
    path = Path(name_or_path)
    if path.suffix in (".yaml", ".yml"):
        return path
    shipped = sorted(p.stem for p in sweep_spec_dir().glob("*.yaml"))
    if str(name_or_path) not in shipped:
        raise ValueError(f"unknown sweep {name_or_path!r}: give a YAML file or one of "
                         f"{shipped}")
    return sweep_spec_dir() / f"{name_or_path}.yaml"


def load_sweep(path):
    """Reads and checks a spec; ValueError naming what is wrong (nothing runs before)."""
    path = spec_path(path)
    where = f"sweep spec {path}"
    try:
        raw = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as error:
        raise ValueError(f"cannot read the {where}: {one_line(error)}") from None
    if not isinstance(raw, dict):
        raise ValueError(f"{where}: must be a mapping with scenario, controllers and grid")
    unknown = sorted(set(raw) - {"scenario", "duration", "controllers", "grid", "random"})
    if unknown:
        raise ValueError(f"{where}: unknown field {unknown[0]!r} (fields: scenario, duration, "
                         "controllers, grid, random)")
    grid_raw = raw.get("grid") or {}
    head_raw = {k: v for k, v in raw.items() if k != "grid"}
    try:
        head = yaml_load_typed(schema=SweepHead, data=yaml.safe_dump(head_raw))
    except (RuntimeError, TypeError, ValueError) as error:
        raise ValueError(f"{where}: {one_line(error)}") from None
    if not head.scenario:
        raise ValueError(f"{where}: scenario is missing (a shipped name or a YAML path)")
    scenario_ref = head.scenario
    if scenario_ref.endswith((".yaml", ".yml")) and not Path(scenario_ref).is_absolute():
        scenario_ref = str(path.parent / scenario_ref)
    scenario = load_scenario(scenario_ref)
    if head.duration is not None:
        scenario.duration = head.duration
        scenario.validate()
    if not head.controllers:
        raise ValueError(f"{where}: controllers is empty")
    for controller in head.controllers:
        try:
            controller_entry(controller)
        except ValueError as error:
            raise ValueError(f"{where}: {error}") from None
    if not isinstance(grid_raw, dict) or not grid_raw and not (head.random and
                                                               head.random.samples):
        raise ValueError(f"{where}: the grid is empty (and there are no random samples)")
    grid = {}
    for key, values in grid_raw.items():
        if not isinstance(values, list) or not values:
            raise ValueError(f"{where}: grid {key} must be a non-empty list, got {values!r}")
        grid[key] = _typed_values(key, values, _key_type(key, head.controllers, where), where)
    ranges = {}
    if head.random is not None:
        if head.random.samples < 0:
            raise ValueError(f"{where}: random.samples must be >= 0")
        for key, bounds in head.random.ranges.items():
            kind = _key_type(key, head.controllers, where)
            if kind not in (float, int) or len(bounds) != 2 or not bounds[0] <= bounds[1] \
                    or not all(math.isfinite(b) for b in bounds):
                raise ValueError(f"{where}: random.ranges {key} must be [low, high] of a "
                                 f"number field, got {bounds}")
            if key in grid:
                raise ValueError(f"{where}: {key} is both in the grid and in random.ranges")
            ranges[key] = bounds
    keys = list(grid) + list(ranges)
    tasks = []
    rng = np.random.default_rng(head.random.seed if head.random else 0)
    points = [dict(zip(grid, combo)) for combo in itertools.product(*grid.values())] or [{}]
    samples = head.random.samples if head.random and ranges else 0
    for point in points:
        draws = [point] if not samples else [
            {**point, **{k: float(rng.uniform(*b)) for k, b in ranges.items()}}
            for _ in range(samples)]
        for controller in head.controllers:
            known = set(dataclasses.asdict(controller_entry(controller)
                                           .default_parameters()))
            for values in draws:
                mine = {k: v for k, v in values.items()
                        if not k.startswith("controller.") or k.split(".", 1)[1] in known}
                tasks.append(Task(_run_id(scenario.name, scenario.duration, controller, mine),
                                  controller, mine))
    unique = {task.run: task for task in tasks}  # a key a controller lacks repeats its runs
    tasks = list(unique.values())
    for task in tasks:  # every run's values must make a valid scenario and controller
        try:
            apply_values(scenario, task.values)
            _controller_values(task)
        except ValueError as error:
            raise ValueError(f"{where}: run {task.values}: {error}") from None
    scenario_text = yaml.safe_dump(dataclasses.asdict(scenario))
    return Sweep(path, scenario, scenario_text, list(head.controllers), keys, list(grid),
                 tasks)


def _key_type(key, controllers, where):
    if key.startswith("controller."):
        kind = _controller_type(key, controllers)
        if kind is None:
            raise ValueError(f"{where}: no chosen controller ({', '.join(controllers)}) has "
                             f"the parameter {key.split('.', 1)[1]!r}")
        return kind
    kind = _field_type(key)
    if kind is None:
        raise ValueError(f"{where}: unknown key {key!r}: use a scenario field's dotted name "
                         "(e.g. uncertainty.mass_scale, disturbance.force, time_step) or "
                         "controller.<parameter>")
    return kind


def _controller_values(task):
    values = {k.split(".", 1)[1]: v for k, v in task.values.items()
              if k.startswith("controller.")}
    make_controller(task.controller, **values)  # refuses bad values by name
    return values


# ----------------------------------------------------------------------------- workers
_LOOPS = {}  # per worker process: built Diagrams by (scenario, controller, structure)


def execute(task, scenario_text):
    """Runs one task on a worker: the cached Diagram for its structure, a new Context for its
    values. Returns the results row (a dict)."""
    base = yaml_load_typed(schema=ScenarioConfig, data=scenario_text)
    base.validate()
    row = {"run": task.run, "controller": task.controller, "status": "failed",
           "message": ""}
    row.update({k: _cell(v) for k, v in task.values.items()})
    try:
        scenario = apply_values(base, task.values)
        structure = {k: v for k, v in task.values.items()
                     if k not in CONTEXT_KEYS and not k.startswith("controller.")}
        key = (scenario_text, task.controller, json.dumps(structure, sort_keys=True))
        if key not in _LOOPS:
            _LOOPS[key] = build_closed_loop(apply_values(base, structure), task.controller)
        loop = _LOOPS[key]
        context = loop.diagram.CreateDefaultContext()
        loop.set_mass_scale(context, scenario.uncertainty.mass_scale)
        loop.disturbance.set_config(context, scenario.disturbance)
        values = _controller_values(task)
        if values:
            loop.controller.set_parameters(context, **values)
        metrics, _ = run_metrics(simulate(loop, context))
    except Exception as error:  # a failed run is a row, not a lost sweep
        row["message"] = f"{type(error).__name__}: {one_line(error)}"
        return row
    row["status"] = metrics["status"]
    row["message"] = metrics.get("message", "")
    for name in METRICS:
        value = metrics.get(name)
        if isinstance(value, list):
            known = [v for v in value if v is not None]
            value = float(np.mean(known)) if known else None
        row[name] = "" if value is None else value
    return row


def _cell(value):
    return json.dumps(value) if isinstance(value, list) else value


# ----------------------------------------------------------------------------- client
def columns(sweep):
    return ["run", "controller", "status", "message", *sweep.keys, *METRICS]


def finished_runs(path, expected_columns):
    """The run ids already in ``results.csv`` (rows cut short by a kill are dropped)."""
    if not path.exists():
        return set()
    with open(path, newline="") as handle:
        reader = csv.reader(handle)
        header = next(reader, None)
        if header is None:
            return set()
        if header != expected_columns:
            raise ValueError(f"{path} holds another sweep (its columns differ): use another "
                             "--out or remove it")
        return {row[0] for row in reader if len(row) == len(header)}


def run_sweep(spec, out, workers=None, scheduler=None, log=print):
    """Runs (or resumes) a sweep; returns the path of results.csv."""
    from dask.distributed import Client, LocalCluster, as_completed

    from gsp_drake import files

    sweep = load_sweep(spec)
    out = files.writable_folder(out)
    results = out / "results.csv"
    header = columns(sweep)
    done = finished_runs(results, header)
    todo = [task for task in sweep.tasks if task.run not in done]
    log(f"sweep {sweep.spec_path.name}: {len(sweep.tasks)} runs, {len(done)} already in "
        f"{results}, {len(todo)} to run")
    if todo:
        if scheduler:
            client = Client(scheduler)
        else:
            cluster = LocalCluster(n_workers=workers or os.cpu_count(), threads_per_worker=1,
                                   processes=True, dashboard_address=None)
            client = Client(cluster)
        try:
            _gather(client, sweep, todo, results, header, as_completed)
        finally:
            client.close()
            if not scheduler:
                cluster.close()
    write_plots(results, sweep, out)
    return results


def _gather(client, sweep, todo, results, header, as_completed):
    new = not results.exists() or results.stat().st_size == 0
    with open(results, "a", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=header, extrasaction="ignore")
        if new:
            writer.writeheader()
        _repair_last_line(results, handle)
        futures = client.map(execute, todo, scenario_text=sweep.scenario_text, pure=False)
        bar = tqdm(total=len(todo), desc="sweep", unit="run", file=sys.stderr, disable=None)
        with bar:
            for future in as_completed(futures):
                writer.writerow(future.result())
                handle.flush()
                os.fsync(handle.fileno())
                bar.update()


def _repair_last_line(path, handle):
    """A row cut short by a kill: end it, so the next row starts on its own line (the cut
    row has too few cells and ``finished_runs`` ignores it)."""
    handle.flush()
    with open(path, "rb") as reader:
        reader.seek(0, os.SEEK_END)
        if reader.tell() == 0:
            return
        reader.seek(-1, os.SEEK_END)
        if reader.read(1) != b"\n":
            handle.write("\n")


# ----------------------------------------------------------------------------- plots
def read_results(path):
    with open(path, newline="") as handle:
        return [row for row in csv.DictReader(handle)]


def write_plots(results_path, sweep, out, metric="average_tracking_error_m"):
    """A metric against one swept key (a line per controller), heatmaps for two-key grids,
    box plots of the Monte Carlo samples; PNGs in ``out``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from gsp_drake import files
    from gsp_drake.control.registry import CONTROLLERS

    rows = [r for r in read_results(results_path) if r["run"] in
            {t.run for t in sweep.tasks}]
    numeric = [k for k in sweep.keys if all(_number(r.get(k)) is not None for r in rows)]
    random_keys = [k for k in sweep.keys if k not in sweep.grid_keys]
    grid_keys = [k for k in sweep.grid_keys if k in numeric]
    written = []

    def value(row):
        v = _number(row.get(metric)) if row["status"] == "ok" else None
        return np.nan if v is None else v

    if random_keys:
        fig, ax = plt.subplots(figsize=(8, 4.5))
        data = [[value(r) for r in rows if r["controller"] == c] for c in sweep.controllers]
        ax.boxplot([[v for v in d if np.isfinite(v)] or [np.nan] for d in data],
                   tick_labels=[CONTROLLERS[c].label for c in sweep.controllers])
        ax.set(yscale="log", ylabel=metric, title=f"{metric} over the Monte Carlo samples "
               f"({', '.join(random_keys)})")
        files.save_figure(fig, out / "sweep_box.png", dpi=110)
        plt.close(fig)
        written.append("sweep_box.png")
    elif len(grid_keys) == 1:
        key = grid_keys[0]
        fig, ax = plt.subplots(figsize=(8, 4.5))
        for c in sweep.controllers:
            mine = sorted((_number(r[key]), value(r)) for r in rows if r["controller"] == c)
            ax.plot([m[0] for m in mine], [m[1] for m in mine], "o-",
                    color=CONTROLLERS[c].color, label=CONTROLLERS[c].label)
        ax.set(xlabel=key, ylabel=metric, yscale="log", title=f"{metric} against {key}")
        ax.grid(True, which="both", lw=0.3)
        ax.legend(fontsize=8)
        files.save_figure(fig, out / "sweep_line.png", dpi=110)
        plt.close(fig)
        written.append("sweep_line.png")
    elif len(grid_keys) >= 2:
        kx, ky = grid_keys[:2]
        xs = sorted({_number(r[kx]) for r in rows})
        ys = sorted({_number(r[ky]) for r in rows})
        fig, axes = plt.subplots(1, len(sweep.controllers),
                                 figsize=(3.6 * len(sweep.controllers) + 1, 3.8), squeeze=False)
        for ax, c in zip(axes[0], sweep.controllers):
            grid = np.full((len(ys), len(xs)), np.nan)
            for r in rows:
                if r["controller"] == c:
                    grid[ys.index(_number(r[ky])), xs.index(_number(r[kx]))] = value(r)
            image = ax.imshow(np.log10(grid), origin="lower", aspect="auto", cmap="viridis")
            ax.set_xticks(range(len(xs)), [f"{x:g}" for x in xs], rotation=45, fontsize=7)
            ax.set_yticks(range(len(ys)), [f"{y:g}" for y in ys], fontsize=7)
            ax.set(xlabel=kx, ylabel=ky, title=CONTROLLERS[c].label)
            fig.colorbar(image, ax=ax, label=f"log10 {metric}")
        fig.tight_layout()
        files.save_figure(fig, out / "sweep_heatmap.png", dpi=110)
        plt.close(fig)
        written.append("sweep_heatmap.png")
    return written


def _number(text):
    """A cell as a number: a vector (JSON text) gives its Euclidean norm."""
    try:
        value = float(text)
    except (TypeError, ValueError):
        try:
            vector = json.loads(text)
            value = float(np.linalg.norm(vector)) if isinstance(vector, list) else None
        except (TypeError, ValueError):
            return None
    return value if value is not None and math.isfinite(value) else None
