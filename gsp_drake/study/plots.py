"""Figures equivalent to the paper's Figs. 5-14, from the signals of the reproduction runs.

Chattering signals (the sliding-mode controllers' forces and velocity errors switch every
1 ms step) are drawn as a light raw trace under their 20 ms moving average, and the forces of
different controllers get a panel each: drawn raw on one axis, ±140 N of switching hides the
other controllers' forces.
"""

from pathlib import Path

import numpy as np

from gsp_drake import files
from gsp_drake.control.registry import resolve_controller

SMOOTHING_S = 0.02  # moving-average window of the chattering signals
FORCE_SMOOTHING_S = 0.05  # the forces' switching pattern is irregular: 20 ms leave ±5 N
LEG_COLORS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown")


def _entry(name):
    """The registry entry of a controller (label, colour): shipped, registered or a
    module:Class reference alike."""
    return resolve_controller(name)


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _e1(s):
    return s["leg_lengths"] - s["desired_leg_lengths"]


def _e2(s):
    return s["leg_velocities"] - s["desired_leg_velocities"]


def _forces(s):
    return s.get("applied_leg_forces", s["leg_forces"])


def moving_average(values, time, window=SMOOTHING_S):
    """Centred moving average over ``window`` s of (N,) or (N, k) samples (shorter at the
    ends, where the window is cut)."""
    values = np.asarray(values, float)
    step = float(np.median(np.diff(time))) if len(time) > 1 else window
    n = min(max(1, int(round(window / step))), len(values))
    kernel = np.ones(n)
    flat = values.reshape(len(values), -1)
    counts = np.convolve(np.ones(len(values)), kernel, mode="same")
    out = np.column_stack([np.convolve(flat[:, j], kernel, mode="same") / counts
                           for j in range(flat.shape[1])])
    return out.reshape(values.shape)


def _rolling_extremes(low, high, time, window=SMOOTHING_S):
    """Rolling minimum of ``low`` and maximum of ``high`` over ``window`` s."""
    step = float(np.median(np.diff(time))) if len(time) > 1 else window
    n = min(max(1, int(round(window / step))), len(low))
    pad_low = np.pad(low, (n // 2, n - 1 - n // 2), mode="edge")
    pad_high = np.pad(high, (n // 2, n - 1 - n // 2), mode="edge")
    windows = np.lib.stride_tricks.sliding_window_view
    return windows(pad_low, n).min(axis=1), windows(pad_high, n).max(axis=1)


def _lines(ax, runs, names, fn, leg, scale=1.0, lw=1.2):
    for name in names:
        s = runs[name]
        ax.plot(s["time"], scale * fn(s)[:, leg], color=_entry(name).color, lw=lw,
                label=_entry(name).label)


def _chattering(ax, runs, names, fn, leg, scale=1.0):
    """Light raw traces under their 20 ms moving averages."""
    for name in names:
        s = runs[name]
        y = scale * fn(s)[:, leg]
        color = _entry(name).color
        ax.plot(s["time"], y, color=color, lw=0.4, alpha=0.25)
        ax.plot(s["time"], moving_average(y, s["time"]), color=color, lw=1.4,
                label=f"{_entry(name).label} ({1e3 * SMOOTHING_S:.0f} ms mean)")


def _legend_below(fig, ax, ncol=6):
    handles, labels = ax.get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=ncol, fontsize=9, frameon=False)


def _save(fig, out_dir, name, bottom=0.0):
    fig.tight_layout(rect=(0, bottom, 1, 1))
    files.save_figure(fig, Path(out_dir) / name, dpi=110)
    _plt().close(fig)


def _force_panels(runs, names, title, out_dir, name, step_time=None):
    """One panel per controller, the six legs in each: light raw forces, 20 ms averages."""
    plt = _plt()
    fig, axes = plt.subplots(len(names), 1, figsize=(11, 2.1 * len(names) + 0.8),
                             sharex=True)
    for ax, controller in zip(axes, names):
        s = runs[controller]
        f = _forces(s)
        mean = moving_average(f, s["time"], FORCE_SMOOTHING_S)
        # The raw forces of all six legs as one light band: their min and max over 20 ms.
        low_band, high_band = _rolling_extremes(f.min(axis=1), f.max(axis=1), s["time"])
        ax.fill_between(s["time"], low_band, high_band, color="0.85", lw=0,
                        label="raw, all legs")
        for leg in range(6):
            ax.plot(s["time"], mean[:, leg], color=LEG_COLORS[leg], lw=0.9,
                    label=f"leg {leg + 1}")
        if step_time is not None:
            ax.axvline(step_time, color="k", ls=":", lw=0.8)
        ax.set_title(f"{_entry(controller).label}: {1e3 * FORCE_SMOOTHING_S:.0f} ms means "
                     f"(lines); raw forces within [{f.min():.0f}, {f.max():.0f}] N (grey)",
                     fontsize=10)
        ax.set_ylabel("f (N)")
        low, high = np.percentile(mean, [0.5, 99.5])
        pad = 0.15 * (high - low) + 1.0
        ax.set_ylim(low - pad, high + pad)  # the means; the raw switching runs off the axis
        ax.grid(True, lw=0.3)
    axes[-1].set_xlabel("t (s)")
    fig.suptitle(title)
    _legend_below(fig, axes[0], ncol=7)
    _save(fig, out_dir, name, bottom=0.03)


def write_figures(signals, out_dir):
    """``signals[case][controller]`` -> PNGs fig05..fig14 in out_dir."""
    plt = _plt()
    out_dir = Path(out_dir)
    lift, cplx, dist = (signals["vertical_lift"], signals["complex_trajectory"],
                        signals["disturbance_step"])
    three = ["pd", "linear_smc", "finite_time_smc"]
    every = list(cplx)  # the controllers run, in their order

    fig, ax = plt.subplots(1, 2, figsize=(11, 4.2))
    _lines(ax[0], lift, three, _e1, 0, 1e3)
    ax[0].set(title="(a) tracking error, leg 1", xlabel="t (s)", ylabel="e1 (mm)")
    ax[1].plot(lift["pd"]["time"], lift["pd"]["desired_leg_lengths"][:, 0], "k--",
               label="desired")
    _lines(ax[1], lift, three, lambda s: s["leg_lengths"], 0)
    ax[1].set(title="(b) leg 1 length", xlabel="t (s)", ylabel="r (m)")
    for a in ax:
        a.grid(True, lw=0.3)
    fig.suptitle("Case 1, vertical lift (Fig. 5)")
    _legend_below(fig, ax[1])
    _save(fig, out_dir, "fig05_vertical_lift_tracking.png", bottom=0.07)

    fig, ax = plt.subplots(1, 2, figsize=(11, 4.2))
    _chattering(ax[0], lift, three, _e2, 0)
    ax[0].set(title="(a) velocity error, leg 1", xlabel="t (s)", ylabel="e2 (m/s)")
    swing = 0.0
    for name in three:
        s = lift[name]
        ax[1].plot(s["time"], moving_average(_forces(s)[:, 0], s["time"], FORCE_SMOOTHING_S),
                   color=_entry(name).color, lw=1.4)
        swing = max(swing, float(np.abs(_forces(s)[:, 0]).max()))
    ax[1].set(title=f"(b) force, leg 1: {1e3 * FORCE_SMOOTHING_S:.0f} ms means (raw: within "
              f"±{swing:.0f} N)", xlabel="t (s)", ylabel="f (N)")
    for a in ax:
        a.grid(True, lw=0.3)
    fig.suptitle("Case 1, vertical lift (Fig. 6)")
    _legend_below(fig, ax[0], ncol=3)
    _save(fig, out_dir, "fig06_vertical_lift_velocity_force.png", bottom=0.07)

    pair = ["finite_time_smc", "finite_time_smc_sat"]
    fig, ax = plt.subplots(1, 3, figsize=(14, 4.2))
    _lines(ax[0], lift, pair, _e1, 0, 1e3)
    ax[0].set(title="(a) tracking error, leg 1", xlabel="t (s)", ylabel="e1 (mm)")
    for k, name in enumerate(pair):
        s = lift[name]
        f = _forces(s)[:, 0]
        ax[k + 1].plot(s["time"], f, color=_entry(name).color, lw=0.3, alpha=0.3,
                       label="raw")
        ax[k + 1].plot(s["time"], moving_average(f, s["time"], FORCE_SMOOTHING_S), color="k",
                       lw=1.2, label=f"{1e3 * FORCE_SMOOTHING_S:.0f} ms mean")
        ax[k + 1].set(title=f"({'bc'[k]}) force, leg 1: {_entry(name).label}",
                      xlabel="t (s)", ylabel="f (N)")
        ax[k + 1].legend(fontsize=8, loc="upper right")
    ax[2].sharey(ax[1])
    for a in ax:
        a.grid(True, lw=0.3)
    ax[0].legend(fontsize=8)
    fig.suptitle("Case 1: sign vs saturation (Fig. 7), force axes shared")
    _save(fig, out_dir, "fig07_sign_vs_saturation.png")

    fig, ax = plt.subplots(figsize=(9, 4.6))
    for name in every:
        s = cplx[name]
        ax.semilogy(s["time"], 1e3 * np.abs(_e1(s)[:, 0]) + 1e-4,
                    color=_entry(name).color, lw=1.0, label=_entry(name).label)
    ax.set(title="Case 2: tracking error of leg 1 (Fig. 8)", xlabel="t (s)",
           ylabel="|e1| (mm), log scale")
    ax.grid(True, which="both", lw=0.3)
    _legend_below(fig, ax, ncol=5)
    _save(fig, out_dir, "fig08_complex_error_leg1.png", bottom=0.07)

    fig, axes = plt.subplots(2, 3, figsize=(13, 6.6), sharex=True)
    for leg, ax in enumerate(axes.flat):
        ax.plot(cplx["pd"]["time"], cplx["pd"]["desired_leg_lengths"][:, leg], "k--",
                lw=1.5, label="desired")
        _lines(ax, cplx, every, lambda s: s["leg_lengths"], leg)
        ax.set(title=f"leg {leg + 1}", ylabel="r (m)")
        ax.grid(True, lw=0.3)
    for ax in axes[1]:
        ax.set_xlabel("t (s)")
    fig.suptitle("Case 2: leg lengths (Fig. 9); Prop SM and PropSat lie under the desired "
                 "curve")
    _legend_below(fig, axes.flat[0])
    _save(fig, out_dir, "fig09_complex_tracking.png", bottom=0.05)

    fig, ax = plt.subplots(1, 2, figsize=(11, 4.2), sharey=True)
    for k, leg in enumerate((0, 3)):
        _chattering(ax[k], cplx, every, _e2, leg)
        ax[k].set(title=f"velocity error, leg {leg + 1}", xlabel="t (s)", ylabel="e2 (m/s)")
        ax[k].grid(True, lw=0.3)
    fig.suptitle("Case 2: velocity tracking of L1 and L4 (Fig. 10)")
    _legend_below(fig, ax[0], ncol=5)
    _save(fig, out_dir, "fig10_complex_velocity_L1_L4.png", bottom=0.08)

    _force_panels(cplx, every, "Case 2: leg forces (Fig. 11)", out_dir,
                  "fig11_complex_forces.png")

    def position_error(s):
        return np.linalg.norm(s["true_position"] - s["desired_pose"][:, :3], axis=1)

    fig, ax = plt.subplots(figsize=(9, 4.6))
    for name in dist:
        s = dist[name]
        ax.semilogy(s["time"], 1e3 * position_error(s) + 1e-6, color=_entry(name).color,
                    label=_entry(name).label)
    ax.axvline(1.0, color="k", ls=":", lw=0.8)
    ax.set(title="Case 3: platform position error, disturbance step at 1 s (Fig. 12)",
           xlabel="t (s)", ylabel="|p - p_d| (mm), log scale")
    ax.grid(True, which="both", lw=0.3)
    _legend_below(fig, ax, ncol=5)
    _save(fig, out_dir, "fig12_disturbance_error.png", bottom=0.07)

    fig, axes = plt.subplots(1, 3, figsize=(14, 4.4))
    for k, axis in enumerate("xyz"):
        s0 = dist["pd"]
        axes[k].plot(s0["time"], s0["desired_pose"][:, k], "k--", label="desired")
        for name in dist:
            axes[k].plot(dist[name]["time"], dist[name]["true_position"][:, k],
                         color=_entry(name).color, label=_entry(name).label, lw=1.0)
        axes[k].axvline(1.0, color="k", ls=":", lw=0.8)
        axes[k].set(title=f"platform {axis}", xlabel="t (s)", ylabel=f"{axis} (m)")
        axes[k].grid(True, lw=0.3)
    fig.suptitle("Case 3: platform trajectory under the disturbance step at 1 s (Fig. 13)")
    _legend_below(fig, axes[0])
    _save(fig, out_dir, "fig13_disturbance_trajectories.png", bottom=0.08)

    _force_panels(dist, list(dist), "Case 3: leg forces under the disturbance step at 1 s "
                  "(Fig. 14)", out_dir, "fig14_disturbance_forces.png", step_time=1.0)


PLOT_BUCKETS = 1500  # a run plot's traces: at most 2 points a bucket, ~an axis' pixels


def _bucket_starts(n, buckets):
    """First sample of each of ``buckets`` runs of consecutive samples that cover ``n``."""
    return np.unique(np.linspace(0, n, buckets + 1)[:-1].astype(np.int64))


def _envelope(t, y, buckets=PLOT_BUCKETS):
    """A trace decimated for drawing: (t, y) themselves when short, else per bucket of
    consecutive samples its minimum (at the bucket's first time) and maximum (at its last),
    so a line through them spans what the raw trace spans at the plot's resolution (no
    chattering peak is lost, as plain striding would lose it). ``y`` (N,) or (N, k)."""
    n = len(t)
    if n <= 2 * buckets:
        return t, y
    starts = _bucket_starts(n, buckets)
    ends = np.append(starts[1:], n) - 1
    times = np.column_stack([t[starts], t[ends]]).ravel()
    values = np.stack([np.minimum.reduceat(y, starts, axis=0),
                       np.maximum.reduceat(y, starts, axis=0)], axis=1)
    return times, values.reshape(2 * len(starts), *np.shape(y)[1:])


def _band_envelope(t, low, high, buckets=PLOT_BUCKETS):
    """A band (low, high) decimated like ``_envelope``: per bucket the lowest ``low`` and the
    highest ``high``, held over the bucket."""
    n = len(t)
    if n <= 2 * buckets:
        return t, low, high
    starts = _bucket_starts(n, buckets)
    ends = np.append(starts[1:], n) - 1
    times = np.column_stack([t[starts], t[ends]]).ravel()
    return (times, np.repeat(np.minimum.reduceat(low, starts), 2),
            np.repeat(np.maximum.reduceat(high, starts), 2))


def plot_run(signals, out_path, title):
    """Errors and forces of one run (``gsp-drake simulate``). The moving averages and the
    raw band are computed at every step; what is drawn is decimated to at most
    2 x ``PLOT_BUCKETS`` points a trace (min and max a bucket), so an hour's run plots as
    fast and small as a few seconds' and shows the same extremes."""
    plt = _plt()
    fig, ax = plt.subplots(1, 3, figsize=(14, 4.2))
    t = signals["time"]
    e1, e2, forces = _e1(signals), _e2(signals), _forces(signals)
    low_band, high_band = _rolling_extremes(forces.min(axis=1), forces.max(axis=1), t)
    ax[2].fill_between(*_band_envelope(t, low_band, high_band), color="0.85", lw=0)
    del low_band, high_band
    mean_forces = moving_average(forces, t, FORCE_SMOOTHING_S)
    for leg in range(6):
        color = LEG_COLORS[leg]
        ax[0].plot(*_envelope(t, 1e3 * e1[:, leg]), lw=1.0, color=color,
                   label=f"leg {leg + 1}")
        ax[1].plot(*_envelope(t, e2[:, leg]), lw=0.3, alpha=0.25, color=color)
        ax[1].plot(*_envelope(t, moving_average(e2[:, leg], t)), lw=1.1, color=color)
        ax[2].plot(*_envelope(t, mean_forces[:, leg]), lw=1.1, color=color)
    low, high = np.percentile(mean_forces, [0.5, 99.5]) if len(t) else (0.0, 1.0)
    pad = 0.15 * (high - low) + 1.0
    ax[2].set_ylim(low - pad, high + pad)
    ax[0].set(title="tracking error", xlabel="t (s)", ylabel="e1 (mm)")
    ax[1].set(title=f"velocity error (light raw, {1e3 * SMOOTHING_S:.0f} ms mean)",
              xlabel="t (s)", ylabel="e2 (m/s)")
    ax[2].set(title=f"leg forces, {1e3 * FORCE_SMOOTHING_S:.0f} ms means\n(grey: raw, within "
              f"[{forces.min():.0f}, {forces.max():.0f}] N)" if len(t) else "leg forces",
              xlabel="t (s)", ylabel="f (N)")
    for a in ax:
        a.grid(True, lw=0.3)
    fig.suptitle(title)
    _legend_below(fig, ax[0])
    fig.tight_layout(rect=(0, 0.07, 1, 1))
    files.save_figure(fig, out_path, dpi=110)
    plt.close(fig)


# The cue figures, one per head axis: (file stem, axis index, translational?).
CUE_AXES = (("surge", 0, True), ("sway", 1, True), ("heave", 2, True),
            ("roll", 0, False), ("pitch", 1, False), ("yaw", 2, False))
CUE_SMOOTHING_S = 0.05  # the actual platform's stimulus: its 1 kHz chattering averaged


def plot_cue_axis(cue, axis, *, out_path, title):
    """One head axis of a cue run (``gsp-drake cue``), three panels on one time axis: the
    stimulus (the vehicle's specific force or angular velocity, the commanded platform's and
    the actual platform's, the last through a triangular window of 2 × ``CUE_SMOOTHING_S``:
    the sliding-mode controllers' switching puts up to ±100 m/s² of 1 kHz acceleration on
    it, which the otoliths do not pass),
    the platform's position or attitude on that axis (commanded and actual) and what the
    vestibular model perceives of the vehicle and of the platform. ``cue``: the arrays of
    ``cue.npz``; ``axis``: a ``CUE_AXES`` name."""
    rows = {name: (k, translational) for name, k, translational in CUE_AXES}
    if axis not in rows:
        raise ValueError(f"axis must be one of {list(rows)}, got {axis!r}")
    k, translational = rows[axis]
    plt = _plt()
    t = cue["time"]
    kind, unit = ("specific_force", "m/s²") if translational else ("angular_velocity", "rad/s")
    vehicle = cue["vehicle_motion"][:, k if translational else 3 + k]
    commanded = cue[f"commanded_{kind}"][:, k]
    # A moving average of a moving average (a triangular window): a plain one leaves the
    # chattering's velocity at its two ends, (v_end − v_start) / window, as spikes.
    actual = moving_average(moving_average(cue[f"platform_{kind}"][:, k], t, CUE_SMOOTHING_S),
                            t, CUE_SMOOTHING_S)
    if translational:
        scale, pose_unit = 1e3, "mm"
        pose_commanded = cue["commanded_pose"][:, k] - cue["commanded_pose"][0, k]
        pose_actual = cue["platform_pose"][:, k] - cue["commanded_pose"][0, k]
    else:
        scale, pose_unit = np.degrees(1.0), "deg"
        pose_commanded = cue["commanded_pose_rpy"][:, 3 + k]
        pose_actual = cue["platform_pose_rpy"][:, 3 + k]
    fig, ax = plt.subplots(3, 1, figsize=(11, 8.2), sharex=True)
    symbol = ("f_" if translational else "ω_") + "xyz"[k]
    for values, style, label in (
            (vehicle, dict(color="k", lw=1.3), "vehicle"),
            (commanded, dict(color="tab:blue", lw=1.1, ls="--"), "platform, commanded"),
            (actual, dict(color="tab:orange", lw=1.0),
             f"platform, actual ({2e3 * CUE_SMOOTHING_S:.0f} ms triangular mean)")):
        ax[0].plot(*_envelope(t, values), label=label, **style)
    ax[0].set(title=f"stimulus at the head: {symbol}", ylabel=f"{symbol} ({unit})")
    ax[1].plot(*_envelope(t, scale * pose_commanded), color="tab:blue", lw=1.1, ls="--",
               label="commanded")
    ax[1].plot(*_envelope(t, scale * pose_actual), color="tab:orange", lw=1.0,
               label="actual (the station's true pose)")
    what = ("xyz"[k] + " from home") if translational else ("roll", "pitch", "yaw")[k]
    ax[1].set(title=f"platform: {what}", ylabel=f"{what} ({pose_unit})")
    for key, style, label in (
            ("perceived_vehicle", dict(color="k", lw=1.3), "vehicle"),
            ("perceived_commanded", dict(color="tab:blue", lw=1.1, ls="--"),
             "platform, commanded"),
            ("perceived_platform", dict(color="tab:orange", lw=1.0), "platform, actual")):
        ax[2].plot(*_envelope(t, cue[f"{key}_{kind}"][:, k]), label=label, **style)
    organ = "otoliths" if translational else "semicircular canals"
    ax[2].set(title=f"perceived {symbol} ({organ})", ylabel=f"{symbol} ({unit})",
              xlabel="t (s)")
    for a in ax:
        a.grid(True, lw=0.3)
        a.legend(loc="upper right", fontsize=8, framealpha=0.8)
    fig.suptitle(title)
    fig.tight_layout()
    files.save_figure(fig, out_path, dpi=100)
    plt.close(fig)


def write_cue_figures(cue, out_dir, *, title):
    """``cue_<axis>.png`` for the six ``CUE_AXES`` in ``out_dir``; returns their paths."""
    paths = []
    for name, _, _ in CUE_AXES:
        path = Path(out_dir) / f"cue_{name}.png"
        plot_cue_axis(cue, name, out_path=path, title=f"{title}: {name}")
        paths.append(path)
    return paths


__all__ = ["moving_average", "plot_cue_axis", "plot_run", "write_cue_figures",
           "write_figures"]
