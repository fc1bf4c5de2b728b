"""Figures equivalent to the paper's Figs. 5-14, from the signals of the reproduction runs."""

from pathlib import Path

import numpy as np

from gsp_drake import files
from gsp_drake.control.registry import CONTROLLERS


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _e1(s):
    return s["leg_lengths"] - s["desired_leg_lengths"]


def _e2(s):
    return s["leg_velocities"] - s["desired_leg_velocities"]


def _lines(ax, runs, names, fn, leg, scale=1.0, lw=1.0):
    for name in names:
        s = runs[name]
        ax.plot(s["time"], scale * fn(s)[:, leg], color=CONTROLLERS[name].color, lw=lw,
                label=CONTROLLERS[name].label)


def _save(fig, out_dir, name):
    fig.tight_layout()
    files.save_figure(fig, Path(out_dir) / name, dpi=110)
    _plt().close(fig)


def write_figures(signals, out_dir):
    """``signals[case][controller]`` -> PNGs fig05..fig14 in out_dir."""
    plt = _plt()
    out_dir = Path(out_dir)
    lift, cplx, dist = (signals["vertical_lift"], signals["complex_trajectory"],
                        signals["disturbance_step"])
    three = ["pd", "linear_smc", "finite_time_smc"]
    all5 = list(cplx)

    fig, ax = plt.subplots(1, 2, figsize=(11, 3.8))
    _lines(ax[0], lift, three, _e1, 0, 1e3)
    ax[0].set(title="(a) tracking error, leg 1", xlabel="t (s)", ylabel="e1 (mm)")
    ax[1].plot(lift["pd"]["time"], lift["pd"]["desired_leg_lengths"][:, 0], "k--",
               label="desired")
    _lines(ax[1], lift, three, lambda s: s["leg_lengths"], 0)
    ax[1].set(title="(b) leg 1 length", xlabel="t (s)", ylabel="r (m)")
    ax[1].legend()
    fig.suptitle("Case 1, vertical lift (Fig. 5)")
    _save(fig, out_dir, "fig05_vertical_lift_tracking.png")

    fig, ax = plt.subplots(1, 2, figsize=(11, 3.8))
    _lines(ax[0], lift, three, _e2, 0)
    ax[0].set(title="(a) velocity error, leg 1", xlabel="t (s)", ylabel="e2 (m/s)")
    _lines(ax[1], lift, three, lambda s: s["leg_forces"], 0, lw=0.6)
    ax[1].set(title="(b) force, leg 1", xlabel="t (s)", ylabel="f (N)")
    ax[1].legend()
    fig.suptitle("Case 1, vertical lift (Fig. 6)")
    _save(fig, out_dir, "fig06_vertical_lift_velocity_force.png")

    fig, ax = plt.subplots(1, 2, figsize=(11, 3.8))
    pair = ["finite_time_smc", "finite_time_smc_sat"]
    _lines(ax[0], lift, pair, _e1, 0, 1e3)
    ax[0].set(title="(a) tracking error, leg 1", xlabel="t (s)", ylabel="e1 (mm)")
    _lines(ax[1], lift, pair, lambda s: s["leg_forces"], 0, lw=0.6)
    ax[1].set(title="(b) force, leg 1", xlabel="t (s)", ylabel="f (N)")
    ax[1].legend()
    fig.suptitle("Case 1: sign vs saturation (Fig. 7)")
    _save(fig, out_dir, "fig07_sign_vs_saturation.png")

    fig, ax = plt.subplots(figsize=(8, 4))
    _lines(ax, cplx, all5, _e1, 0, 1e3)
    ax.set(title="Case 2: tracking error of leg 1 (Fig. 8)", xlabel="t (s)", ylabel="e1 (mm)",
           yscale="symlog")
    ax.legend()
    _save(fig, out_dir, "fig08_complex_error_leg1.png")

    for name, fn, ylabel, title, fname in (
            ("lengths", lambda s: s["leg_lengths"], "r (m)",
             "Case 2: leg lengths (Fig. 9)", "fig09_complex_tracking.png"),
            ("forces", lambda s: s["leg_forces"], "f (N)",
             "Case 2: leg forces (Fig. 11)", "fig11_complex_forces.png")):
        fig, axes = plt.subplots(2, 3, figsize=(13, 6), sharex=True)
        for leg, ax in enumerate(axes.flat):
            if name == "lengths":
                ax.plot(cplx["pd"]["time"], cplx["pd"]["desired_leg_lengths"][:, leg], "k--",
                        lw=1.5, label="desired")
            _lines(ax, cplx, all5, fn, leg, lw=0.6 if name == "forces" else 1.0)
            ax.set(title=f"leg {leg + 1}", ylabel=ylabel)
        axes.flat[0].legend(fontsize=7)
        fig.suptitle(title)
        _save(fig, out_dir, fname)

    fig, ax = plt.subplots(1, 2, figsize=(11, 3.8))
    for k, leg in enumerate((0, 3)):
        _lines(ax[k], cplx, all5, _e2, leg, lw=0.6)
        ax[k].set(title=f"velocity error, leg {leg + 1}", xlabel="t (s)", ylabel="e2 (m/s)")
    ax[0].legend(fontsize=7)
    fig.suptitle("Case 2: velocity tracking of L1 and L4 (Fig. 10)")
    _save(fig, out_dir, "fig10_complex_velocity_L1_L4.png")

    def position_error(s):
        return np.linalg.norm(s["true_position"] - s["desired_pose"][:, :3], axis=1)

    fig, ax = plt.subplots(figsize=(8, 4))
    for name in dist:
        s = dist[name]
        ax.semilogy(s["time"], 1e3 * position_error(s) + 1e-6, color=CONTROLLERS[name].color,
                    label=CONTROLLERS[name].label)
    ax.axvline(1.0, color="k", ls=":", lw=0.8)
    ax.set(title="Case 3: platform position error, disturbance step at 1 s (Fig. 12)",
           xlabel="t (s)", ylabel="|p - p_d| (mm)")
    ax.legend()
    _save(fig, out_dir, "fig12_disturbance_error.png")

    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8))
    for k, axis in enumerate("xyz"):
        s0 = dist["pd"]
        axes[k].plot(s0["time"], s0["desired_pose"][:, k], "k--", label="desired")
        for name in dist:
            axes[k].plot(dist[name]["time"], dist[name]["true_position"][:, k],
                         color=CONTROLLERS[name].color, label=CONTROLLERS[name].label, lw=0.9)
        axes[k].set(title=f"platform {axis}", xlabel="t (s)", ylabel=f"{axis} (m)")
    axes[0].legend(fontsize=7)
    fig.suptitle("Case 3: platform trajectory under the disturbance step (Fig. 13)")
    _save(fig, out_dir, "fig13_disturbance_trajectories.png")

    fig, axes = plt.subplots(2, 3, figsize=(13, 6), sharex=True)
    for leg, ax in enumerate(axes.flat):
        _lines(ax, dist, list(dist), lambda s: s["leg_forces"], leg, lw=0.6)
        ax.axvline(1.0, color="k", ls=":", lw=0.8)
        ax.set(title=f"leg {leg + 1}", ylabel="f (N)")
    axes.flat[0].legend(fontsize=7)
    fig.suptitle("Case 3: leg forces under the disturbance step (Fig. 14)")
    _save(fig, out_dir, "fig14_disturbance_forces.png")


def plot_run(signals, out_path, title):
    """Errors and forces of one run (``gsp-drake simulate``)."""
    plt = _plt()
    fig, ax = plt.subplots(1, 3, figsize=(14, 3.8))
    t = signals["time"]
    for leg in range(6):
        ax[0].plot(t, 1e3 * _e1(signals)[:, leg], lw=0.8, label=f"leg {leg + 1}")
        ax[1].plot(t, _e2(signals)[:, leg], lw=0.6)
        ax[2].plot(t, signals["leg_forces"][:, leg], lw=0.6)
    ax[0].set(title="tracking error", xlabel="t (s)", ylabel="e1 (mm)")
    ax[1].set(title="velocity error", xlabel="t (s)", ylabel="e2 (m/s)")
    ax[2].set(title="leg forces", xlabel="t (s)", ylabel="f (N)")
    ax[0].legend(fontsize=7)
    fig.suptitle(title)
    fig.tight_layout()
    files.save_figure(fig, out_path, dpi=110)
    plt.close(fig)


__all__ = ["write_figures", "plot_run"]
