"""Figures equivalent to the paper's Figs. 5-14, from the signals of the reproduction runs.

Chattering signals (the sliding-mode controllers' forces and velocity errors switch every
1 ms step) are drawn as a light raw trace under their 20 ms moving average, and the forces of
different controllers get a panel each: drawn raw on one axis, ±140 N of switching hides the
other controllers' forces.
"""

from collections.abc import Callable, Mapping
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from gsp_drake.control.registry import ControllerEntry, resolve_controller
from gsp_drake.plotting import (
    FORCE_SMOOTHING_S,
    LEG_COLORS,
    SMOOTHING_S,
    Signals,
    applied_forces,
    legend_below,
    length_errors,
    moving_average,
    pyplot,
    rolling_extremes,
    save_figure,
    velocity_errors,
)

if TYPE_CHECKING:  # matplotlib is imported when a figure is drawn
    from matplotlib.axes import Axes

Runs = Mapping[str, Signals]  # one case's signals by controller
SignalFn = Callable[[Signals], np.ndarray]  # a run's (N, 6) signal of the legs


def _entry(name: str) -> ControllerEntry:
    """The registry entry of a controller (label, colour): shipped, registered or a
    module:Class reference alike."""
    return resolve_controller(name)


def _lines(ax: "Axes", runs: Runs, names: list[str], fn: SignalFn, leg: int,
           scale: float = 1.0, lw: float = 1.2) -> None:
    for name in names:
        s = runs[name]
        ax.plot(s["time"], scale * fn(s)[:, leg], color=_entry(name).color, lw=lw,
                label=_entry(name).label)


def _chattering(ax: "Axes", runs: Runs, names: list[str], fn: SignalFn, leg: int,
                scale: float = 1.0) -> None:
    """Light raw traces under their 20 ms moving averages."""
    for name in names:
        s = runs[name]
        y = scale * fn(s)[:, leg]
        color = _entry(name).color
        ax.plot(s["time"], y, color=color, lw=0.4, alpha=0.25)
        ax.plot(s["time"], moving_average(y, s["time"]), color=color, lw=1.4,
                label=f"{_entry(name).label} ({1e3 * SMOOTHING_S:.0f} ms mean)")


def _force_panels(runs: Runs, names: list[str], title: str, out_dir: Path, name: str,
                  step_time: float | None = None) -> None:
    """One panel per controller, the six legs in each: light raw forces, 20 ms averages."""
    plt = pyplot()
    fig, axes = plt.subplots(len(names), 1, figsize=(11, 2.1 * len(names) + 0.8),
                             sharex=True)
    for ax, controller in zip(axes, names):
        s = runs[controller]
        f = applied_forces(s)
        mean = moving_average(f, s["time"], FORCE_SMOOTHING_S)
        # The raw forces of all six legs as one light band: their min and max over 20 ms.
        low_band, high_band = rolling_extremes(f.min(axis=1), f.max(axis=1), s["time"])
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
    legend_below(fig, axes[0], ncol=7)
    save_figure(fig, out_dir, name, bottom=0.03)


def write_figures(signals: Mapping[str, Mapping[str, Signals]], out_dir: str | Path) -> None:
    """``signals[case][controller]`` -> PNGs fig05..fig14 in out_dir."""
    out_dir = Path(out_dir)
    lift, cplx, dist = (signals["vertical_lift"], signals["complex_trajectory"],
                        signals["disturbance_step"])
    three = ["pd", "linear_smc", "finite_time_smc"]
    every = list(cplx)  # the controllers run, in their order
    _fig05_lift_tracking(lift, three, out_dir)
    _fig06_lift_velocity_force(lift, three, out_dir)
    _fig07_sign_vs_saturation(lift, out_dir)
    _fig08_complex_error(cplx, every, out_dir)
    _fig09_complex_tracking(cplx, every, out_dir)
    _fig10_complex_velocity(cplx, every, out_dir)
    _force_panels(cplx, every, "Case 2: leg forces (Fig. 11)", out_dir,
                  "fig11_complex_forces.png")
    _fig12_disturbance_error(dist, out_dir)
    _fig13_disturbance_trajectories(dist, out_dir)
    _force_panels(dist, list(dist), "Case 3: leg forces under the disturbance step at 1 s "
                  "(Fig. 14)", out_dir, "fig14_disturbance_forces.png", step_time=1.0)


def _fig05_lift_tracking(lift: Runs, three: list[str], out_dir: Path) -> None:
    """Fig. 5: case 1's tracking error and length of leg 1."""
    plt = pyplot()
    fig, ax = plt.subplots(1, 2, figsize=(11, 4.2))
    _lines(ax[0], lift, three, length_errors, 0, 1e3)
    ax[0].set(title="(a) tracking error, leg 1", xlabel="t (s)", ylabel="e1 (mm)")
    ax[1].plot(lift["pd"]["time"], lift["pd"]["desired_leg_lengths"][:, 0], "k--",
               label="desired")
    _lines(ax[1], lift, three, lambda s: s["leg_lengths"], 0)
    ax[1].set(title="(b) leg 1 length", xlabel="t (s)", ylabel="r (m)")
    for a in ax:
        a.grid(True, lw=0.3)
    fig.suptitle("Case 1, vertical lift (Fig. 5)")
    legend_below(fig, ax[1])
    save_figure(fig, out_dir, "fig05_vertical_lift_tracking.png", bottom=0.07)


def _fig06_lift_velocity_force(lift: Runs, three: list[str], out_dir: Path) -> None:
    """Fig. 6: case 1's velocity error and force of leg 1."""
    plt = pyplot()
    fig, ax = plt.subplots(1, 2, figsize=(11, 4.2))
    _chattering(ax[0], lift, three, velocity_errors, 0)
    ax[0].set(title="(a) velocity error, leg 1", xlabel="t (s)", ylabel="e2 (m/s)")
    swing = 0.0
    for name in three:
        s = lift[name]
        ax[1].plot(s["time"], moving_average(applied_forces(s)[:, 0], s["time"], FORCE_SMOOTHING_S),
                   color=_entry(name).color, lw=1.4)
        swing = max(swing, float(np.abs(applied_forces(s)[:, 0]).max()))
    ax[1].set(title=f"(b) force, leg 1: {1e3 * FORCE_SMOOTHING_S:.0f} ms means (raw: within "
              f"±{swing:.0f} N)", xlabel="t (s)", ylabel="f (N)")
    for a in ax:
        a.grid(True, lw=0.3)
    fig.suptitle("Case 1, vertical lift (Fig. 6)")
    legend_below(fig, ax[0], ncol=3)
    save_figure(fig, out_dir, "fig06_vertical_lift_velocity_force.png", bottom=0.07)


def _fig07_sign_vs_saturation(lift: Runs, out_dir: Path) -> None:
    """Fig. 7: case 1's finite-time SMC with the sign function against the saturation."""
    plt = pyplot()
    pair = ["finite_time_smc", "finite_time_smc_sat"]
    fig, ax = plt.subplots(1, 3, figsize=(14, 4.2))
    _lines(ax[0], lift, pair, length_errors, 0, 1e3)
    ax[0].set(title="(a) tracking error, leg 1", xlabel="t (s)", ylabel="e1 (mm)")
    for k, name in enumerate(pair):
        s = lift[name]
        f = applied_forces(s)[:, 0]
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
    save_figure(fig, out_dir, "fig07_sign_vs_saturation.png")


def _fig08_complex_error(cplx: Runs, every: list[str], out_dir: Path) -> None:
    """Fig. 8: case 2's tracking error of leg 1, on a log scale."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(9, 4.6))
    for name in every:
        s = cplx[name]
        ax.semilogy(s["time"], 1e3 * np.abs(length_errors(s)[:, 0]) + 1e-4,
                    color=_entry(name).color, lw=1.0, label=_entry(name).label)
    ax.set(title="Case 2: tracking error of leg 1 (Fig. 8)", xlabel="t (s)",
           ylabel="|e1| (mm), log scale")
    ax.grid(True, which="both", lw=0.3)
    legend_below(fig, ax, ncol=5)
    save_figure(fig, out_dir, "fig08_complex_error_leg1.png", bottom=0.07)


def _fig09_complex_tracking(cplx: Runs, every: list[str], out_dir: Path) -> None:
    """Fig. 9: case 2's six leg lengths against the desired ones."""
    plt = pyplot()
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
    legend_below(fig, axes.flat[0])
    save_figure(fig, out_dir, "fig09_complex_tracking.png", bottom=0.05)


def _fig10_complex_velocity(cplx: Runs, every: list[str], out_dir: Path) -> None:
    """Fig. 10: case 2's velocity errors of legs 1 and 4."""
    plt = pyplot()
    fig, ax = plt.subplots(1, 2, figsize=(11, 4.2), sharey=True)
    for k, leg in enumerate((0, 3)):
        _chattering(ax[k], cplx, every, velocity_errors, leg)
        ax[k].set(title=f"velocity error, leg {leg + 1}", xlabel="t (s)", ylabel="e2 (m/s)")
        ax[k].grid(True, lw=0.3)
    fig.suptitle("Case 2: velocity tracking of L1 and L4 (Fig. 10)")
    legend_below(fig, ax[0], ncol=5)
    save_figure(fig, out_dir, "fig10_complex_velocity_L1_L4.png", bottom=0.08)


def _position_error(s: Signals) -> np.ndarray:
    """|p - p_d| (N,), m: the platform's position error."""
    return np.linalg.norm(s["true_position"] - s["desired_pose"][:, :3], axis=1)


def _fig12_disturbance_error(dist: Runs, out_dir: Path) -> None:
    """Fig. 12: case 3's platform position error, on a log scale."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(9, 4.6))
    for name in dist:
        s = dist[name]
        ax.semilogy(s["time"], 1e3 * _position_error(s) + 1e-6, color=_entry(name).color,
                    label=_entry(name).label)
    ax.axvline(1.0, color="k", ls=":", lw=0.8)
    ax.set(title="Case 3: platform position error, disturbance step at 1 s (Fig. 12)",
           xlabel="t (s)", ylabel="|p - p_d| (mm), log scale")
    ax.grid(True, which="both", lw=0.3)
    legend_below(fig, ax, ncol=5)
    save_figure(fig, out_dir, "fig12_disturbance_error.png", bottom=0.07)


def _fig13_disturbance_trajectories(dist: Runs, out_dir: Path) -> None:
    """Fig. 13: case 3's platform x, y and z against the desired ones."""
    plt = pyplot()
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
    legend_below(fig, axes[0])
    save_figure(fig, out_dir, "fig13_disturbance_trajectories.png", bottom=0.08)
