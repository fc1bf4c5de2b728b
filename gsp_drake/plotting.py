"""What every figure of the package draws with: matplotlib on the Agg backend (no display),
the leg colours, the signals' errors and forces, moving averages and rolling extremes, and
min/max envelopes that decimate a long trace to about an axis' pixels."""

from collections.abc import Mapping
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gsp_drake import files

if TYPE_CHECKING:  # matplotlib is imported when a figure is drawn
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

Signals = Mapping[str, NDArray[np.float64]]  # a run's logged signals by name

SMOOTHING_S = 0.02  # moving-average window of the chattering signals


FORCE_SMOOTHING_S = 0.05  # the forces' switching pattern is irregular: 20 ms leave ±5 N


LEG_COLORS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown")


def pyplot() -> ModuleType:
    """matplotlib.pyplot on the Agg backend (no display)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def length_errors(s: Signals) -> NDArray[np.float64]:
    """Leg length errors r - r_d (N, 6), m."""
    return s["leg_lengths"] - s["desired_leg_lengths"]


def velocity_errors(s: Signals) -> NDArray[np.float64]:
    """Leg velocity errors ṙ - ṙ_d (N, 6), m/s."""
    return s["leg_velocities"] - s["desired_leg_velocities"]


def applied_forces(s: Signals) -> NDArray[np.float64]:
    """The leg forces the legs applied (N, 6): the drives' output where logged, else the
    commanded forces."""
    return s.get("applied_leg_forces", s["leg_forces"])


def moving_average(values: ArrayLike, time: NDArray[np.float64],
                   window: float = SMOOTHING_S) -> NDArray[np.float64]:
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


def rolling_extremes(low: NDArray[np.float64], high: NDArray[np.float64],
                     time: NDArray[np.float64], window: float = SMOOTHING_S
                     ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Rolling minimum of ``low`` and maximum of ``high`` over ``window`` s."""
    step = float(np.median(np.diff(time))) if len(time) > 1 else window
    n = min(max(1, int(round(window / step))), len(low))
    pad_low = np.pad(low, (n // 2, n - 1 - n // 2), mode="edge")
    pad_high = np.pad(high, (n // 2, n - 1 - n // 2), mode="edge")
    windows = np.lib.stride_tricks.sliding_window_view
    return windows(pad_low, n).min(axis=1), windows(pad_high, n).max(axis=1)


def legend_below(fig: "Figure", ax: "Axes", ncol: int = 6) -> None:
    """One legend of ``ax``'s lines under the figure, in ``ncol`` columns."""
    handles, labels = ax.get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=ncol, fontsize=9, frameon=False)


def save_figure(fig: "Figure", out_dir: str | Path, name: str, bottom: float = 0.0) -> None:
    """Lay ``fig`` out (leaving ``bottom`` of its height for a legend), write it to
    ``out_dir/name`` and close it."""
    fig.tight_layout(rect=(0, bottom, 1, 1))
    files.save_figure(fig, Path(out_dir) / name, dpi=110)
    pyplot().close(fig)


PLOT_BUCKETS = 1500  # a run plot's traces: at most 2 points a bucket, ~an axis' pixels


def _bucket_starts(n: int, buckets: int) -> NDArray[np.int64]:
    """First sample of each of ``buckets`` runs of consecutive samples that cover ``n``."""
    return np.unique(np.linspace(0, n, buckets + 1)[:-1].astype(np.int64))


def envelope(t: NDArray[np.float64], y: NDArray[np.float64], buckets: int = PLOT_BUCKETS
             ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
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


def band_envelope(t: NDArray[np.float64], low: NDArray[np.float64], high: NDArray[np.float64],
                  buckets: int = PLOT_BUCKETS
                  ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """A band (low, high) decimated like ``envelope``: per bucket the lowest ``low`` and the
    highest ``high``, held over the bucket."""
    n = len(t)
    if n <= 2 * buckets:
        return t, low, high
    starts = _bucket_starts(n, buckets)
    ends = np.append(starts[1:], n) - 1
    times = np.column_stack([t[starts], t[ends]]).ravel()
    return (times, np.repeat(np.minimum.reduceat(low, starts), 2),
            np.repeat(np.maximum.reduceat(high, starts), 2))
