"""The scorecard's battery: one fixed, documented set of runs per controller, on the sweep
engine (Dask), and the scorecard's metrics from its results.

The battery, per controller (every run 2 s at 1 ms, the plant 1.2 x the model unless the grid
says otherwise; errors are the final-second average tracking error, mean of the six legs):

============ ================================================== ==========================
part         runs                                               metrics
============ ================================================== ==========================
case2        Case 2 (complex trajectory)                        error, convergence, effort,
                                                                force total variation
case3        Case 3 with its step at 50, 100, 150 N (z) and     error per step
             its 10 N m torque
robustness   Case 3 over mass scale {0.6, 0.8, 1, 1.2, 1.5, 2}  share of cells < 1 mm
             x step {0, 50, 100, 150} N
noise        Case 2, leg-length noise sigma 1e-4 and 1e-3 m     error per sigma
quantization Case 2, encoder resolution 1e-5 m                  error
delay        Case 2, sensor delay 2 steps                       error
saturation   Case 2, forces saturated at 150 N                  error
============ ================================================== ==========================

Each metric (a scorecard column) is defined once, in ``gsp_drake.metrics.METRICS``: its part,
the run it reads, its unit, goal and whether ``tune`` may use it; ``COLUMNS`` and ``GOALS``
are the table's, and each metric's part and grid cell are checked against ``PARTS`` on import.

Every run's status is kept: a diverged or failed run scores as failed, named in
``failed_runs`` (and its metrics are absent, never made up). Runs shared by two parts (Case 3
at mass 1.2 is also a robustness cell) run once.
"""

import dataclasses
import math
import os
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from gsp_drake.metrics import METRICS, ScorecardMetric
from gsp_drake.sweeps.spec import DEFAULT_MAX_RUNS, Sweep, build_sweep
from gsp_drake.sweeps.sweep import SweepResult, read_results, run_studies

STEPS_N = (50.0, 100.0, 150.0)
ROBUSTNESS_MASS_SCALES = (0.6, 0.8, 1.0, 1.2, 1.5, 2.0)
ROBUSTNESS_STEPS_N = (0.0, 50.0, 100.0, 150.0)
NOISE_STD_M = (1e-4, 1e-3)


def _steps(values: Iterable[float]) -> list[list[float]]:
    """Step forces of ``values`` N along z, as the grid's vectors."""
    return [[0.0, 0.0, float(v)] for v in values]


# part -> (scenario, grid): the battery's one definition (the metrics: ``metrics.METRICS``).
PARTS: dict[str, tuple[str, dict[str, list[Any]]]] = {
    "case2": ("complex_trajectory", {}),
    "case3": ("disturbance_step", {"disturbance.step_force": _steps(STEPS_N)}),
    "robustness": ("disturbance_step", {
        "uncertainty.mass_scale": list(ROBUSTNESS_MASS_SCALES),
        "disturbance.step_force": _steps(ROBUSTNESS_STEPS_N)}),
    "noise": ("complex_trajectory", {"faults.sensor_noise_std": list(NOISE_STD_M)}),
    "quantization": ("complex_trajectory", {"faults.sensor_resolution": [1e-5]}),
    "delay": ("complex_trajectory", {"faults.sensor_delay_steps": [2]}),
    "saturation": ("complex_trajectory", {"faults.force_saturation": [150.0]}),
}



def cells(part: str) -> int:
    """How many runs a battery part has (its grid's cells)."""
    return math.prod(len(values) for values in PARTS[part][1].values())


def check_metric(metric: ScorecardMetric) -> None:
    """ValueError unless a scorecard metric reads a battery part, at one cell of its grid
    (a "run" metric of a part of several runs names them all in ``where``)."""
    where = f"scorecard metric {metric.name!r}"
    if metric.part is None:
        return
    if metric.part not in PARTS:
        raise ValueError(f"{where}: part {metric.part!r} is not a battery part (parts: "
                         f"{', '.join(PARTS)})")
    grid = PARTS[metric.part][1]
    for key, value in metric.where:
        if key not in grid or not any(_same(value, v) for v in grid[key]):
            raise ValueError(f"{where}: {key} = {value} is not in part {metric.part!r}'s grid")
    if metric.kind == "run" and cells(metric.part) > 1 and \
            {k for k, _ in metric.where} != set(grid):
        raise ValueError(f"{where}: where must name part {metric.part!r}'s grid values "
                         f"({', '.join(grid) or 'none'})")


def _same(a: Any, b: Any) -> bool:
    """Two grid values alike (vectors element by element)."""
    return bool(np.shape(a) == np.shape(b) and np.allclose(a, b, rtol=1e-12, atol=0.0))


for _metric in METRICS:  # a metric of a part the battery has not is refused on import
    check_metric(_metric)

# scorecard.csv's columns, in order (the names are the interface): the table's.
COLUMNS = ("controller", *(m.name for m in METRICS))

# The all-claims goal (every claim of the paper at once): the proposed controller's Case 2
# error here, the paper's Prop SM effort (Table 3), the saturation study's force total variation at
# delta = 1e-4, and Case 3 rejection below 1 mm (each the table's ``goal``).
GOALS = {m.name: m.goal for m in METRICS if m.goal is not None}


def battery_sweeps(controller: str, *, parameters: Mapping[str, Any] | None = None,
                   max_runs: int = DEFAULT_MAX_RUNS, scenario_overlay: str | None = None,
                   parts: Iterable[str] | None = None) -> dict[str, Sweep]:
    """The battery's sweeps of one controller (a shipped name, a registered entry point or
    ``package.module:Class``) with its fixed ``parameters`` over the defaults;
    ``scenario_overlay`` (a YAML mapping, e.g. ``{drives: {kind: electric}}``) is written over
    every part's scenario; ``parts``: only these (default all)."""
    fixed = {controller: dict(parameters)} if parameters else None
    return {part: build_sweep({"scenario": scenario, "controllers": [controller],
                               "grid": grid}, Path(f"battery-{part}.yaml"),
                              max_runs=max_runs, parameters=fixed, allow_empty_grid=True,
                              scenario_overlay=scenario_overlay)
            for part, (scenario, grid) in PARTS.items() if parts is None or part in parts}


def folder_name(controller: str) -> str:
    """A controller reference as a folder name (``mypkg.mod:Cls`` -> ``mypkg.mod-Cls``)."""
    return "".join(c if c.isalnum() or c in "._-" else "-" for c in controller)


@dataclasses.dataclass
class Scorecard:
    """One controller's battery: its scorecard row (``COLUMNS``) and its failed runs."""

    controller: str
    row: dict[str, Any]
    failures: list[dict[str, Any]]


def run_battery(controllers: Iterable[str], out: "str | os.PathLike[str]", *,
                parameters: Mapping[str, Mapping[str, Any]] | None = None,
                workers: int | None = None, scheduler: str | None = None,
                scheduler_timeout: float = 10.0, log: Callable[[str], None] = print,
                client: Any = None, scenario_overlay: str | None = None) -> list[Scorecard]:
    """Runs (or resumes) the battery of each controller into ``out/runs/<controller>/<part>/``
    on one Dask cluster, all runs interleaved; returns the scorecards. ``parameters``: fixed
    parameters per controller; ``scenario_overlay``: written over every part's scenario."""
    parameters = parameters or {}
    out = Path(out)
    controllers = list(controllers)
    jobs: list[tuple[Sweep, Path]] = []
    names: list[tuple[str, str]] = []
    for controller in controllers:
        sweeps = battery_sweeps(controller, parameters=parameters.get(controller),
                                scenario_overlay=scenario_overlay)
        for part, sweep in sweeps.items():
            jobs.append((sweep, out / "runs" / folder_name(controller) / part))
            names.append((controller, part))
    results = run_studies(jobs, workers=workers, scheduler=scheduler, log=log, client=client,
                          scheduler_timeout=scheduler_timeout, plots=False)
    by_controller: dict[str, dict[str, SweepResult]] = {}
    for (controller, part), result in zip(names, results):
        by_controller.setdefault(controller, {})[part] = result
    return [score(controller, by_controller[controller]) for controller in controllers]


def score(controller: str, parts: dict[str, SweepResult]) -> Scorecard:
    """The scorecard row of one controller from its battery's results."""
    return score_rows(controller, {part: read_results(result.results)
                                   for part, result in parts.items()})


def score_rows(controller: str, rows: Mapping[str, list[dict]]) -> Scorecard:
    """The scorecard row of one controller from its battery's result rows by part (the rows
    ``sweep.execute`` returns or results.csv holds; a part left out gives None metrics), each
    metric as ``metrics.METRICS`` defines it."""
    rows = {part: rows.get(part, []) for part in PARTS}
    failures = [{"part": part, "status": r["status"], "message": r["message"],
                 **{k: r[k] for k in r if "." in k}}
                for part, found in rows.items() for r in found if r["status"] != "ok"]
    row: dict[str, Any] = {"controller": controller}
    for metric in METRICS:
        part = metric.part
        row[metric.name] = metric.value(rows[part] if part else [],
                                        cells=cells(part) if part else 0,
                                        failed=len(failures))
    return Scorecard(controller, row, failures)


def meets_goals(row: Mapping[str, Any]) -> dict[str, bool]:
    """Which of the all-claims goals a scorecard row meets (a missing value meets none)."""
    return {m.name: m.meets_goal(row.get(m.name)) for m in METRICS if m.goal is not None}
