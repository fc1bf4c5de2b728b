"""A run's metrics: the paper's (Sec. 4.2, Tables 2 and 3) and a few more, the limit events a
user must know of, and the design margins along the run: below the programs and every study,
which all read a run through ``run_metrics``."""

import numpy as np

from gsp_drake.kinematics import design, lm_kernels


def tracking_metrics(time, e1, forces, time_step, final_window=1.0, convergence_run=100):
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
    convergence = []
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


def limit_events(time, lengths, forces, stroke_limits, force_limit, tolerance=1e-4):
    """The moments a user must know of, per leg: at a stroke limit (within ``tolerance`` m of
    it or past it: the plant's limits are compliant) and a commanded force beyond the plant's
    effort limit (which the plant clamps). Each event: leg (1-6), first time (s), total time
    (s), and the worst value (m past the limit; N commanded)."""
    time = np.asarray(time)
    step = float(np.median(np.diff(time))) if len(time) > 1 else 0.0
    low, high = stroke_limits
    events = {"stroke_limit": [], "force_clamped": []}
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


def current_limit_events(time, current_limited, commanded_forces,
                         params) -> list[dict]:
    """The current-limit events of a run, per leg that hit it: leg (1-n), first time (s),
    total time (s) and the worst commanded current (A, |leg force command| / force_per_amp),
    from the logs of ``current_limited`` and of the leg force command (like
    ``gsp_drake.metrics.limit_events``' "force_clamped")."""
    time = np.asarray(time, dtype=float)
    limited = np.asarray(current_limited, dtype=float) > 0.5
    commanded = np.abs(np.asarray(commanded_forces, dtype=float)) / params.force_per_amp
    if limited.shape != commanded.shape or limited.shape[0] != time.shape[0]:
        raise ValueError(f"time {time.shape}, current_limited {limited.shape} and "
                         f"commanded_forces {commanded.shape} must have one row per step")
    step = float(np.median(np.diff(time))) if len(time) > 1 else 0.0
    events = []
    for leg in range(limited.shape[1]):
        hit = limited[:, leg]
        if hit.any():
            events.append({"leg": leg + 1, "first_time_s": float(time[hit][0]),
                           "total_time_s": float(hit.sum() * step),
                           "worst_commanded_A": float(commanded[hit, leg].max())})
    return events


def platform_pose_from_state(gsp, states):
    """(p (N, 3), quaternion (N, 4)) of the platform from logged plant states."""
    index = gsp.platform_position_indices  # quaternion w-x-y-z, then p_WPo
    return states[:, index[4:]], states[:, index[:4]]


def design_margins(gsp, states, lengths):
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


def run_metrics(run):
    """(metrics dict, signals dict) of a ``Run``. Every metrics dict has a ``status`` and the
    limit ``events``; a diverged run's has where and why it stopped, and no tracking metrics
    (they would describe a run that is not valid)."""
    s, scenario, gsp = run.signals, run.loop.scenario, run.loop.gsp
    forces = s.get("applied_leg_forces", s["leg_forces"])
    events = limit_events(s["time"], s["leg_lengths"], s["leg_forces"],
                          gsp.geometry.stroke_limits, gsp.geometry.max_leg_force)
    drives = run.loop.station.drives
    if drives is not None:  # status: the six loop gaps, then the six current-limited flags
        events["current_limited"] = current_limit_events(
            s["time"], s["status"][:, 6:], s["leg_forces"], drives.params)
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
