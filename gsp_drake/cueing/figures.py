"""The cue run's figures: per axis the vehicle's specific force and angular velocity, what
the washout commands, what the platform gives and what a person perceives of each."""

from collections.abc import Mapping
from pathlib import Path

import numpy as np

from gsp_drake import files
from gsp_drake.plotting import envelope, moving_average, pyplot

CUE_AXES = (("surge", 0, True), ("sway", 1, True), ("heave", 2, True),
            ("roll", 0, False), ("pitch", 1, False), ("yaw", 2, False))


CUE_SMOOTHING_S = 0.05  # the actual platform's stimulus: its 1 kHz chattering averaged


def plot_cue_axis(cue: Mapping[str, np.ndarray], axis: str, *, out_path: str | Path,
                  title: str) -> None:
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
    plt = pyplot()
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
        ax[0].plot(*envelope(t, values), label=label, **style)
    ax[0].set(title=f"stimulus at the head: {symbol}", ylabel=f"{symbol} ({unit})")
    ax[1].plot(*envelope(t, scale * pose_commanded), color="tab:blue", lw=1.1, ls="--",
               label="commanded")
    ax[1].plot(*envelope(t, scale * pose_actual), color="tab:orange", lw=1.0,
               label="actual (the station's true pose)")
    what = ("xyz"[k] + " from home") if translational else ("roll", "pitch", "yaw")[k]
    ax[1].set(title=f"platform: {what}", ylabel=f"{what} ({pose_unit})")
    for key, style, label in (
            ("perceived_vehicle", dict(color="k", lw=1.3), "vehicle"),
            ("perceived_commanded", dict(color="tab:blue", lw=1.1, ls="--"),
             "platform, commanded"),
            ("perceived_platform", dict(color="tab:orange", lw=1.0), "platform, actual")):
        ax[2].plot(*envelope(t, cue[f"{key}_{kind}"][:, k]), label=label, **style)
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


def write_cue_figures(cue: Mapping[str, np.ndarray], out_dir: str | Path, *, title: str
                      ) -> list[Path]:
    """``cue_<axis>.png`` for the six ``CUE_AXES`` in ``out_dir``; returns their paths."""
    paths = []
    for name, _, _ in CUE_AXES:
        path = Path(out_dir) / f"cue_{name}.png"
        plot_cue_axis(cue, name, out_path=path, title=f"{title}: {name}")
        paths.append(path)
    return paths
