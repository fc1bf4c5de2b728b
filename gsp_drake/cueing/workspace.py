"""Does a cue fit the platform? Stroke margins of the cueing filter's poses (inverse
kinematics), the largest translational scale that keeps a manoeuvre inside the stroke, and
the figures of one manoeuvre (excursion, margins, perceived errors) in one call."""

import dataclasses
import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from gsp_drake.cueing.motion_csv import VehicleMotion, resample
from gsp_drake.cueing.vestibular import perception_errors, platform_motion
from gsp_drake.cueing.washout import CueingParameters, CueingRun, simulate_cueing
from gsp_drake.errors import shorten
from gsp_drake.geometry import GspGeometry
from gsp_drake.kinematics.poses import inverse_kinematics
from gsp_drake.metrics import limit_events

DEFAULT_MARGIN = 0.01  # m: as the workspace the initializers are trained on keeps


@dataclasses.dataclass(frozen=True)
class StrokeMargins:
    """Over a pose sequence: the smallest distance of each leg (1-6) to either stroke limit
    (m; negative: past it), the worst leg and when, and the stroke events the closed loop's
    metrics would list (``gsp_drake.metrics.limit_events``: a leg within 0.1 mm of a
    limit or past it)."""

    min_margin_m: float
    min_margin_per_leg_m: tuple[float, ...]
    worst_leg: int
    worst_time_s: float
    stroke_events: list[dict[str, Any]]

    def to_dict(self) -> dict[str, Any]:
        """The fields, JSON-ready."""
        return dataclasses.asdict(self) | {"min_margin_per_leg_m":
                                           list(self.min_margin_per_leg_m)}


def stroke_margins(time: ArrayLike, position: ArrayLike, quaternion: ArrayLike, *,
                   geometry: GspGeometry | None = None) -> StrokeMargins:
    """Stroke margins of the poses (position (N, 3), unit quaternion (N, 4)) at ``time``
    (N,), by inverse kinematics of ``geometry`` (default: Table 1)."""
    geometry = geometry if geometry is not None else GspGeometry.default()
    time = np.asarray(time, dtype=float)
    lengths = inverse_kinematics(geometry, position, quaternion)
    if lengths.shape != (len(time), 6):
        raise ValueError(f"time (N,) and poses (N, ...) must have the same N, got {len(time)} "
                         f"and {lengths.shape[0] if lengths.ndim == 2 else lengths.shape}")
    low, high = geometry.stroke_limits
    margins = np.minimum(lengths - low, high - lengths)
    per_leg = margins.min(axis=0)
    worst_leg = int(np.argmin(per_leg))
    worst_step = int(np.argmin(margins[:, worst_leg]))
    events = limit_events(time, lengths, np.zeros_like(lengths), geometry.stroke_limits,
                          np.inf)["stroke_limit"]
    return StrokeMargins(min_margin_m=float(per_leg.min()),
                         min_margin_per_leg_m=tuple(float(m) for m in per_leg),
                         worst_leg=worst_leg + 1, worst_time_s=float(time[worst_step]),
                         stroke_events=events)


def run_margins(run: CueingRun, geometry: GspGeometry | None = None) -> StrokeMargins:
    """``stroke_margins`` of a cueing run's poses."""
    return stroke_margins(run.time, run.position, run.quaternion, geometry=geometry)


@dataclasses.dataclass(frozen=True)
class WorkspaceScale:
    """The largest factor of the translational cue (scale and limit together) that keeps a
    manoeuvre ``margin_m`` inside the stroke: ``factor`` (within ``tolerance``), the margin
    it leaves, and whether the search hit ``max_factor`` (then the stroke is not what limits)
    or found nothing (even without a translational cue, tilt and rotation leave the stroke
    margin: ``feasible`` False, ``factor`` 0)."""

    factor: float
    min_margin_m: float
    margin_m: float
    feasible: bool
    at_max_factor: bool
    runs: int


def _check_positive(name: str, value: Any, *, allow_zero: bool = False) -> float:
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {shorten(value)}") from None
    if not (math.isfinite(number) and (number >= 0 if allow_zero else number > 0)):
        raise ValueError(f"{name} = {shorten(value)}: must be "
                         f"{'non-negative' if allow_zero else 'positive'} and finite")
    return number


def workspace_scale(motion: VehicleMotion, *, parameters: CueingParameters | None = None,
                    time_step: float, geometry: GspGeometry | None = None,
                    margin: float = DEFAULT_MARGIN, max_factor: float = 4.0,
                    tolerance: float = 0.01) -> WorkspaceScale:
    """Bisection on the factor c of the translational channel (``CueingParameters.
    with_translational_factor``: scale and limit times c) for the largest c ≤ ``max_factor``
    whose run of the filter keeps every leg at least ``margin`` (m) from its stroke limits;
    one filter run per trial (the factor is a structural parameter of the Diagram). The
    excursion grows with c, so the feasible factors are an interval from 0 (checked at its
    ends)."""
    parameters = parameters if parameters is not None else CueingParameters()
    geometry = geometry if geometry is not None else GspGeometry.default()
    margin = _check_positive("margin", margin, allow_zero=True)
    max_factor = _check_positive("max_factor", max_factor)
    tolerance = _check_positive("tolerance", tolerance)
    grid = resample(motion, time_step)
    runs = 0

    def worst(factor: float) -> float:
        nonlocal runs
        runs += 1
        run = simulate_cueing(grid.time, grid.samples,
                              parameters.with_translational_factor(factor),
                              time_step=time_step, home_position=geometry.home_position)
        return run_margins(run, geometry).min_margin_m

    top = worst(max_factor)
    if top >= margin:
        return WorkspaceScale(max_factor, top, margin, True, True, runs)
    bottom = worst(0.0)
    if bottom < margin:
        return WorkspaceScale(0.0, bottom, margin, False, False, runs)
    low, high, low_margin = 0.0, max_factor, bottom
    while high - low > tolerance:
        middle = 0.5 * (low + high)
        value = worst(middle)
        if value >= margin:
            low, low_margin = middle, value
        else:
            high = middle
    return WorkspaceScale(low, low_margin, margin, True, False, runs)


def evaluate_cueing(motion: VehicleMotion, *, parameters: CueingParameters | None = None,
                    time_step: float, geometry: GspGeometry | None = None,
                    head_offset: ArrayLike = (0.0, 0.0, 0.0), max_lag: float = 5.0
                    ) -> dict[str, Any]:
    """One manoeuvre through the filter alone (the commanded poses, i.e. a platform that
    tracks them exactly): peak excursion from home (m) and attitude (deg), stroke margins,
    and the perceived errors of the platform's motion (``platform_motion`` of the poses, the
    head at ``head_offset``) against the vehicle's. JSON-ready."""
    geometry = geometry if geometry is not None else GspGeometry.default()
    grid = resample(motion, time_step)
    run = simulate_cueing(grid.time, grid.samples, parameters, time_step=time_step,
                          home_position=geometry.home_position)
    offset = run.position - geometry.home_position
    platform = platform_motion(run.time, run.position, run.quaternion,
                               head_offset=head_offset)
    return {
        "duration_s": float(run.time[-1]),
        "peak_excursion_m": np.max(np.abs(offset), axis=0).tolist(),
        "peak_attitude_deg": np.degrees(np.max(np.abs(run.pose_rpy[:, 3:]), axis=0)).tolist(),
        "final_offset_m": offset[-1].tolist(),
        "stroke": run_margins(run, geometry).to_dict(),
        **perception_errors(grid, platform, max_lag=max_lag),
    }
