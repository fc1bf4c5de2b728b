"""A run's plot: its tracking errors, velocity errors and leg forces against time, decimated
to min/max envelopes (a 60 s run at 1 kHz draws as fast as a 2 s one)."""

from pathlib import Path

import numpy as np

from gsp_drake import files
from gsp_drake.plotting import (
    FORCE_SMOOTHING_S,
    LEG_COLORS,
    SMOOTHING_S,
    Signals,
    applied_forces,
    band_envelope,
    envelope,
    legend_below,
    length_errors,
    moving_average,
    pyplot,
    rolling_extremes,
    velocity_errors,
)


def plot_run(signals: Signals, out_path: str | Path, title: str) -> None:
    """Errors and forces of one run (``gsp-drake simulate``). The moving averages and the
    raw band are computed at every step; what is drawn is decimated to at most
    2 x ``PLOT_BUCKETS`` points a trace (min and max a bucket), so an hour's run plots as
    fast and small as a few seconds' and shows the same extremes."""
    plt = pyplot()
    fig, ax = plt.subplots(1, 3, figsize=(14, 4.2))
    t = signals["time"]
    e1, e2, forces = length_errors(signals), velocity_errors(signals), applied_forces(signals)
    low_band, high_band = rolling_extremes(forces.min(axis=1), forces.max(axis=1), t)
    ax[2].fill_between(*band_envelope(t, low_band, high_band), color="0.85", lw=0)
    del low_band, high_band
    mean_forces = moving_average(forces, t, FORCE_SMOOTHING_S)
    for leg in range(6):
        color = LEG_COLORS[leg]
        ax[0].plot(*envelope(t, 1e3 * e1[:, leg]), lw=1.0, color=color,
                   label=f"leg {leg + 1}")
        ax[1].plot(*envelope(t, e2[:, leg]), lw=0.3, alpha=0.25, color=color)
        ax[1].plot(*envelope(t, moving_average(e2[:, leg], t)), lw=1.1, color=color)
        ax[2].plot(*envelope(t, mean_forces[:, leg]), lw=1.1, color=color)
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
    legend_below(fig, ax[0])
    fig.tight_layout(rect=(0, 0.07, 1, 1))
    files.save_figure(fig, out_path, dpi=110)
    plt.close(fig)
