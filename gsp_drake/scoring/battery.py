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

Every run's status is kept: a diverged or failed run scores as failed, named in
``failed_runs`` (and its metrics are absent, never made up). Runs shared by two parts (Case 3
at mass 1.2 is also a robustness cell) run once.
"""

import dataclasses
import json
import math
from pathlib import Path

import numpy as np

from gsp_drake.sweeps.spec import DEFAULT_MAX_RUNS, Sweep, build_sweep
from gsp_drake.sweeps.sweep import SweepResult, read_results, run_studies

STEPS_N = (50.0, 100.0, 150.0)
ROBUSTNESS_MASS_SCALES = (0.6, 0.8, 1.0, 1.2, 1.5, 2.0)
ROBUSTNESS_STEPS_N = (0.0, 50.0, 100.0, 150.0)
ROBUSTNESS_LIMIT_M = 1e-3
NOISE_STD_M = (1e-4, 1e-3)


def _steps(values):
    return [[0.0, 0.0, float(v)] for v in values]


# part -> (scenario, grid): the battery's one definition.
PARTS = {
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

# scorecard.csv's columns, in order (the names are the interface).
COLUMNS = ("controller", "case2_error_m", "case2_convergence_steps", "case2_effort_N2s",
           "case2_force_tv_N", "case3_step50_error_m", "case3_step100_error_m",
           "case3_step150_error_m", "robustness_share", "noise_1e-4_error_m",
           "noise_1e-3_error_m", "quantization_1e-5_error_m", "delay_2_error_m",
           "saturation_150N_error_m", "failed_runs")

# The all-claims goal (issue 15, section 3): the proposed controller's Case 2 error here, the
# paper's Prop SM effort (Table 3), the saturation study's force total variation at
# delta = 1e-4, and Case 3 rejection below 1 mm.
GOALS = {"case2_error_m": 3.7e-5, "case2_effort_N2s": 188.0, "case2_force_tv_N": 1.4e4,
         "case3_step100_error_m": 1e-3}


def battery_sweeps(controller: str, *, parameters: dict | None = None,
                   max_runs: int = DEFAULT_MAX_RUNS, scenario_overlay: str | None = None,
                   parts=None) -> dict[str, Sweep]:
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
    row: dict
    failures: list[dict]


def run_battery(controllers, out, *, parameters=None, workers=None, scheduler=None,
                scheduler_timeout=10.0, log=print, client=None,
                scenario_overlay: str | None = None) -> list[Scorecard]:
    """Runs (or resumes) the battery of each controller into ``out/runs/<controller>/<part>/``
    on one Dask cluster, all runs interleaved; returns the scorecards. ``parameters``: fixed
    parameters per controller; ``scenario_overlay``: written over every part's scenario."""
    parameters = parameters or {}
    out = Path(out)
    jobs, names = [], []
    for controller in controllers:
        sweeps = battery_sweeps(controller, parameters=parameters.get(controller),
                                scenario_overlay=scenario_overlay)
        for part, sweep in sweeps.items():
            jobs.append((sweep, out / "runs" / folder_name(controller) / part))
            names.append((controller, part))
    results = run_studies(jobs, workers=workers, scheduler=scheduler, log=log, client=client,
                          scheduler_timeout=scheduler_timeout, plots=False)
    by_controller = {}
    for (controller, part), result in zip(names, results):
        by_controller.setdefault(controller, {})[part] = result
    return [score(controller, by_controller[controller]) for controller in controllers]


def number(text):
    """A results cell (or a value) as a finite float, else None."""
    try:
        value = float(text)
    except (TypeError, ValueError):
        return None
    return value if math.isfinite(value) else None


def score(controller: str, parts: dict[str, SweepResult]) -> Scorecard:
    """The scorecard row of one controller from its battery's results."""
    return score_rows(controller, {part: read_results(result.results)
                                   for part, result in parts.items()})


# Which battery part each scorecard metric comes from (a tuning objective runs only these).
METRIC_PARTS = {"case2_error_m": "case2", "case2_convergence_steps": "case2",
                "case2_effort_N2s": "case2", "case2_force_tv_N": "case2",
                "case3_step50_error_m": "case3", "case3_step100_error_m": "case3",
                "case3_step150_error_m": "case3", "robustness_share": "robustness",
                "noise_1e-4_error_m": "noise", "noise_1e-3_error_m": "noise",
                "quantization_1e-5_error_m": "quantization", "delay_2_error_m": "delay",
                "saturation_150N_error_m": "saturation"}


def score_rows(controller: str, rows: dict[str, list[dict]]) -> Scorecard:
    """The scorecard row of one controller from its battery's result rows by part (the rows
    ``sweep.execute`` returns or results.csv holds; a part left out gives None metrics)."""
    rows = {part: rows.get(part, []) for part in PARTS}
    failures = [{"part": part, "status": r["status"], "message": r["message"],
                 **{k: r[k] for k in r if "." in k}}
                for part, found in rows.items() for r in found if r["status"] != "ok"]

    def value(part, metric, **where):
        for r in rows[part]:
            if r["status"] == "ok" and all(_match(r.get(k), v) for k, v in where.items()):
                return number(r[metric])
        return None

    error = "average_tracking_error_m"
    row = {"controller": controller,
           "case2_error_m": value("case2", error),
           "case2_convergence_steps": value("case2", "convergence_time_steps"),
           "case2_effort_N2s": value("case2", "control_effort_N2s"),
           "case2_force_tv_N": value("case2", "force_total_variation_N")}
    for step in STEPS_N:
        row[f"case3_step{step:g}_error_m"] = value(
            "case3", error, **{"disturbance.step_force": [0.0, 0.0, step]})
    cells = rows["robustness"]
    held = sum(r["status"] == "ok" and (number(r[error]) or np.inf) < ROBUSTNESS_LIMIT_M
               for r in cells)
    expected = len(ROBUSTNESS_MASS_SCALES) * len(ROBUSTNESS_STEPS_N)
    row["robustness_share"] = held / expected if len(cells) == expected else None
    row = {k: (None if v is None else float(v)) if k != "controller" else v
           for k, v in row.items()}
    for std in NOISE_STD_M:
        row[f"noise_{std:.0e}_error_m".replace("e-0", "e-")] = value(
            "noise", error, **{"faults.sensor_noise_std": std})
    row["quantization_1e-5_error_m"] = value("quantization", error)
    row["delay_2_error_m"] = value("delay", error)
    row["saturation_150N_error_m"] = value("saturation", error)
    row["failed_runs"] = len(failures)
    return Scorecard(controller, {k: row.get(k) for k in COLUMNS}, failures)


def _match(cell, wanted):
    """A results cell (text, vectors as JSON) against a value."""
    if cell is None or cell == "":
        return False
    try:
        found = json.loads(cell) if isinstance(cell, str) else cell
    except ValueError:
        return False
    return np.allclose(found, wanted, rtol=1e-12, atol=0.0)


def meets_goals(row: dict) -> dict[str, bool]:
    """Which of the all-claims goals a scorecard row meets (a missing value meets none)."""
    return {k: row.get(k) is not None and row[k] <= limit for k, limit in GOALS.items()}
