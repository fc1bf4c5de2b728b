"""The paper's metrics (Sec. 4.2, Tables 2 and 3) and a few more, from a finished run."""

import numpy as np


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
