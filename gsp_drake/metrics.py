"""A run's metrics: the paper's (Sec. 4.2, Tables 2 and 3) and a few more, the limit events a
user must know of, and the design margins along the run: below the programs and every study,
which all read a run through ``run_metrics``; and the scorecard's metrics, each defined once
(``METRICS``)."""

import dataclasses
import json
import math
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from gsp_drake.errors import shorten
from gsp_drake.kinematics import design, lm_kernels

if TYPE_CHECKING:
    from gsp_drake.model.plant import GspPlant


def tracking_metrics(time: np.ndarray, e1: np.ndarray, forces: np.ndarray, time_step: float,
                     final_window: float = 1.0,
                     convergence_run: int = 100) -> dict[str, Any]:
    """Per-leg metrics of errors e1 (N, 6) and forces (N, 6) sampled every ``time_step``.

    - average tracking error: mean |e1| over the final ``final_window`` s;
    - convergence time: the earliest step from which |e1| stays below twice that average for
      at least ``convergence_run`` consecutive steps (None if never);
    - control effort: ∫ f² dt (N² s);
    - force total variation Σ |f[k+1] - f[k]| (a chattering index);
    - peak |e1| over the final window.
    """
    time, e1, forces = np.asarray(time), np.abs(np.asarray(e1)), np.asarray(forces)
    final = time >= time[-1] - final_window + 0.5 * time_step
    average = e1[final].mean(axis=0)
    convergence: list[int | None] = []
    for leg in range(e1.shape[1]):
        below = e1[:, leg] < 2.0 * average[leg]
        steps = None
        run = 0
        for k in range(len(below) - 1, -1, -1):
            run = run + 1 if below[k] else 0
            if run >= convergence_run:
                steps = k
        # steps is the earliest start of a run of at least `convergence_run` samples below.
        convergence.append(None if steps is None else int(steps))
    return {
        "average_tracking_error_m": average.tolist(),
        "convergence_time_steps": convergence,
        "control_effort_N2s": (np.sum(forces ** 2, axis=0) * time_step).tolist(),
        "force_total_variation_N": np.sum(np.abs(np.diff(forces, axis=0)), axis=0).tolist(),
        "peak_tracking_error_final_1s_m": e1[final].max(axis=0).tolist(),
    }


def limit_events(time: ArrayLike, lengths: np.ndarray, forces: np.ndarray,
                 stroke_limits: Sequence[float] | np.ndarray, force_limit: float,
                 tolerance: float = 1e-4) -> dict[str, list[dict[str, Any]]]:
    """The moments a user must know of, per leg: at a stroke limit (within ``tolerance`` m of
    it or past it: the plant's limits are compliant) and a commanded force beyond the plant's
    effort limit (which the plant clamps). Each event: leg (1-6), first time (s), total time
    (s), and the worst value (m past the limit; N commanded)."""
    time = np.asarray(time)
    step = float(np.median(np.diff(time))) if len(time) > 1 else 0.0
    low, high = stroke_limits
    events: dict[str, list[dict[str, Any]]] = {"stroke_limit": [], "force_clamped": []}
    for leg in range(6):
        r, f = lengths[:, leg], forces[:, leg]
        at_stroke = (r <= low + tolerance) | (r >= high - tolerance)
        if at_stroke.any():
            overshoot = np.maximum(low - r, r - high)
            events["stroke_limit"].append({
                "leg": leg + 1, "first_time_s": float(time[at_stroke][0]),
                "total_time_s": float(at_stroke.sum() * step),
                "worst_past_limit_m": float(max(overshoot.max(), 0.0))})
        clamped = np.abs(f) > force_limit
        if clamped.any():
            events["force_clamped"].append({
                "leg": leg + 1, "first_time_s": float(time[clamped][0]),
                "total_time_s": float(clamped.sum() * step),
                "worst_commanded_N": float(np.abs(f).max())})
    return events


def platform_pose_from_state(gsp: "GspPlant",
                             states: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(p (N, 3), quaternion (N, 4)) of the platform from logged plant states."""
    index = gsp.platform_position_indices  # quaternion w-x-y-z, then p_WPo
    return states[:, index[4:]], states[:, index[:4]]


def design_margins(gsp: "GspPlant", states: np.ndarray,
                   lengths: np.ndarray) -> dict[str, Any]:
    """What a designer checks along a run, per leg: the smallest stroke margin (m; negative:
    past a limit), the largest universal-joint and ball-joint deflections from their home
    directions (deg) at the plant's poses, and the largest leg-Jacobian (Frobenius) condition
    number met."""
    geometry = gsp.geometry
    low, high = geometry.stroke_limits
    margin = np.minimum(lengths - low, high - lengths).min(axis=0)
    position, quaternion = platform_pose_from_state(gsp, states)
    quaternion = quaternion / np.linalg.norm(quaternion, axis=1, keepdims=True)
    kinematics = design.pose_kinematics(geometry, position, quaternion)
    universal, ball = design.joint_deflections_deg(geometry, kinematics, quaternion)
    condition, _ = lm_kernels.leg_jacobian_conditions(
        np.ascontiguousarray(np.hstack([position, quaternion])),
        np.ascontiguousarray(geometry.base_points),
        np.ascontiguousarray(geometry.platform_points))
    return {"min_stroke_margin_m": margin.tolist(),
            "max_universal_angle_deg": universal.max(axis=0).tolist(),
            "max_ball_angle_deg": ball.max(axis=0).tolist(),
            "max_condition_number": float(np.max(condition))}


def run_metrics(run: Any) -> tuple[dict[str, Any], dict[str, Any]]:
    """(metrics dict, signals dict) of a ``Run``. Every metrics dict has a ``status`` and the
    limit ``events``; a diverged run's has where and why it stopped, and no tracking metrics
    (they would describe a run that is not valid)."""
    s, scenario, gsp = run.signals, run.loop.scenario, run.loop.gsp
    forces = s.get("applied_leg_forces", s["leg_forces"])
    events = limit_events(s["time"], s["leg_lengths"], s["leg_forces"],
                          gsp.geometry.stroke_limits, gsp.geometry.max_leg_force)
    events.update(run.loop.station.drive.events(s))  # the drive kind's (current limits)
    p_true, q_true = platform_pose_from_state(gsp, s["plant_state"])
    signals = dict(s)
    signals["true_position"], signals["true_quaternion"] = p_true, q_true
    if run.status != "ok":
        return {"status": run.status, "message": str(run.failure),
                "diverged_at_s": run.failure.time, "signal": run.failure.signal,
                "events": events, "sim_wall_time_s": run.wall_time_s,
                "simulated_time_s": float(s["time"][-1]) if len(s["time"]) else 0.0}, signals
    e1 = s["leg_lengths"] - s["desired_leg_lengths"]
    metrics = {"status": "ok", **tracking_metrics(s["time"], e1, forces, scenario.time_step)}
    del e1
    gaps = s["loop_closure_gaps"].max(axis=1)
    if "pose_estimate" in s:
        fk_error = float(np.max(np.linalg.norm(s["pose_estimate"][:, :3] - p_true, axis=1)))
        metrics["fk_iterations_median"] = float(np.median(s["fk_status"][1:, 1]))
    else:
        fk_error = None
    metrics.update({
        "max_loop_closure_violation_m": float(gaps.max()),
        "max_fk_position_error_m": fk_error,
        "sim_wall_time_s": run.wall_time_s,
        "simulated_time_s": float(s["time"][-1]),
        "events": events,
    })
    # The margins' vectorised kinematics take ~1.1 KB a step: computed a block of steps at a
    # time and combined (minima of the minima, maxima of the maxima: the same numbers).
    block_steps, margins = 20_000, None
    for start in range(0, len(s["time"]), block_steps):
        block = slice(start, start + block_steps)
        part = design_margins(gsp, s["plant_state"][block], s["leg_lengths"][block])
        if margins is None:
            margins = part
            continue
        for key, value in part.items():
            pick = {"min": np.minimum, "max": np.maximum}[key.split("_")[0]]
            both = pick(margins[key], value)
            margins[key] = both.tolist() if isinstance(value, list) else float(both)
    metrics["margins"] = margins
    return metrics, signals


# ----------------------------------------------------------------------- the scorecard's metrics
# A scorecard metric's unit, and how its name ends (the CSV header names the unit).
UNITS = {"m": "_m", "steps": "_steps", "N² s": "_N2s", "N": "_N", "share": "_share",
         "runs": "_runs"}
KINDS = ("run", "share", "failed")


@dataclasses.dataclass(frozen=True)
class ScorecardMetric:
    """One scorecard column, defined once (in ``METRICS``): the battery computes it from its
    runs, the scorecard writes and plots it, ``tune`` may search on it (if ``tunable``), and
    the shipped reference CSV is checked against it.

    How it is computed from the battery's result rows (one per run, a run's metrics as
    ``run_metrics`` gives them, the six legs' mean): ``kind`` "run": ``source`` of the ok run
    of battery part ``part`` at the grid values ``where`` (the part's run if it has one);
    "share": the share of the part's runs (None unless all are there) that are ok with
    ``source`` below ``below``; "failed": how many runs of the whole battery are not ok.
    ``better``: "lower" or "higher";
    ``goal``: the all-claims goal (the paper's claim it checks), if it has one.
    """

    name: str
    unit: str
    part: str | None = None
    where: tuple[tuple[str, float | tuple[float, ...]], ...] = ()
    source: str = "average_tracking_error_m"
    kind: str = "run"
    below: float | None = None
    tunable: bool = True
    better: str = "lower"
    goal: float | None = None

    def __post_init__(self) -> None:
        problem = None
        if self.unit not in UNITS:
            problem = f"unit {self.unit!r} is not one of {', '.join(UNITS)}"
        elif not self.name.endswith(UNITS[self.unit]):
            problem = f"a metric in {self.unit} is named ...{UNITS[self.unit]}"
        elif self.kind not in KINDS:
            problem = f"kind {self.kind!r} is not one of {', '.join(KINDS)}"
        elif (self.part is None) != (self.kind == "failed"):
            problem = "a part is given unless the kind is 'failed' (of the whole battery)"
        elif (self.below is None) != (self.kind != "share"):
            problem = "below is given for a share, and only for it"
        elif self.better not in ("lower", "higher"):
            problem = f"better must be 'lower' or 'higher', got {self.better!r}"
        elif self.kind == "failed" and self.tunable:
            problem = "a count of failed runs is not tunable (a failed trial is pruned)"
        if problem:
            raise ValueError(f"scorecard metric {self.name!r}: {problem}")

    def value(self, rows: Sequence[Mapping[str, Any]], *, cells: int,
              failed: int) -> float | int | None:
        """Its value from its part's result rows (``cells``: the part's runs; ``failed``:
        the battery's runs not ok); None when the run it reads is not there or not ok."""
        if self.kind == "failed":
            return failed
        if self.kind == "share":
            assert self.below is not None
            held = sum(r["status"] == "ok" and (number(r[self.source]) or np.inf) < self.below
                       for r in rows)
            return held / cells if len(rows) == cells else None
        for r in rows:
            if r["status"] == "ok" and all(_match(r.get(k), v) for k, v in self.where):
                return number(r[self.source])
        return None

    def meets_goal(self, value: float | None) -> bool:
        """Whether ``value`` meets its goal (a missing value meets none)."""
        if self.goal is None or value is None:
            return False
        return value <= self.goal if self.better == "lower" else value >= self.goal

    def problem(self, value: float | None) -> str | None:
        """What is wrong with a scorecard value of it (None: nothing; a missing value is
        allowed): a number of its unit's range."""
        if value is None:
            return None
        if not math.isfinite(value):
            return f"{self.name} = {value!r} is not finite"
        if self.unit == "share" and not 0.0 <= value <= 1.0:
            return f"{self.name} = {value:g} is not a share in [0, 1]"
        if self.kind == "failed" and not float(value).is_integer():
            return f"{self.name} = {value:g} is not a whole count"
        if value < 0:
            return f"{self.name} = {value:g} is negative"
        return None


def _step(newton: float) -> tuple[tuple[str, tuple[float, ...]], ...]:
    """The grid value of Case 3's step force of ``newton`` N along z."""
    return (("disturbance.step_force", (0.0, 0.0, newton)),)


# The scorecard's columns after ``controller``, in order: the one definition of each.
METRICS: tuple[ScorecardMetric, ...] = (
    ScorecardMetric("case2_error_m", "m", "case2", goal=3.7e-5),
    ScorecardMetric("case2_convergence_steps", "steps", "case2",
                    source="convergence_time_steps"),
    ScorecardMetric("case2_effort_N2s", "N² s", "case2", source="control_effort_N2s",
                    goal=188.0),
    ScorecardMetric("case2_force_tv_N", "N", "case2", source="force_total_variation_N",
                    goal=1.4e4),
    ScorecardMetric("case3_step50_error_m", "m", "case3", _step(50.0)),
    ScorecardMetric("case3_step100_error_m", "m", "case3", _step(100.0), goal=1e-3),
    ScorecardMetric("case3_step150_error_m", "m", "case3", _step(150.0)),
    ScorecardMetric("robustness_share", "share", "robustness", kind="share", below=1e-3,
                    better="higher"),
    ScorecardMetric("noise_1e-4_error_m", "m", "noise", (("faults.sensor_noise_std", 1e-4),)),
    ScorecardMetric("noise_1e-3_error_m", "m", "noise", (("faults.sensor_noise_std", 1e-3),)),
    ScorecardMetric("quantization_1e-5_error_m", "m", "quantization"),
    ScorecardMetric("delay_2_error_m", "m", "delay"),
    ScorecardMetric("saturation_150N_error_m", "m", "saturation"),
    ScorecardMetric("failed_runs", "runs", kind="failed", tunable=False),
)
METRICS_BY_NAME = {m.name: m for m in METRICS}


def scorecard_metric(name: object, *, tunable: bool = False) -> ScorecardMetric:
    """The scorecard metric ``name`` (``tunable``: one ``tune`` may search on); ValueError
    naming the known ones."""
    metric = METRICS_BY_NAME.get(name) if isinstance(name, str) else None
    allowed = [m.name for m in METRICS if m.tunable or not tunable]
    if metric is None:
        raise ValueError(f"unknown metric {shorten(str(name))!r} (metrics: "
                         f"{', '.join(allowed)})")
    if tunable and not metric.tunable:
        raise ValueError(f"metric {name!r} cannot be tuned on (tunable metrics: "
                         f"{', '.join(allowed)})")
    return metric


def number(text: Any) -> float | None:
    """A results cell (or a value) as a finite float, else None."""
    try:
        value = float(text)
    except (TypeError, ValueError):
        return None
    return value if math.isfinite(value) else None


def _match(cell: Any, wanted: float | tuple[float, ...]) -> bool:
    """A results cell (text, vectors as JSON) against a value."""
    if cell is None or cell == "":
        return False
    try:
        found = json.loads(cell) if isinstance(cell, str) else cell
    except ValueError:
        return False
    return bool(np.allclose(found, wanted, rtol=1e-12, atol=0.0))
