"""The faults study of the README: each controller's tracking error against leg-sensor noise
σ and encoder quantization, the FK estimate's pose error against σ, and what a failed leg
does to each controller (Case 2, 2 s at 1 ms; one run per point).

    python scripts/fault_study.py --out results/faults
"""

import argparse
import copy
from pathlib import Path
from typing import TYPE_CHECKING, Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from gsp_drake import files  # noqa: E402
from gsp_drake.control.registry import resolve_controller  # noqa: E402
from gsp_drake.paper.names import PAPER_CONTROLLERS  # noqa: E402
from gsp_drake.simulation import build_closed_loop, load_scenario, simulate  # noqa: E402

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

LEVELS = [1e-6, 1e-5, 1e-4, 1e-3]
FAILED_LEG, FAILED_AT = 1, 1.0


def _run(scenario: Any, controller: str, **faults: float | int) -> tuple[dict, dict, Any]:
    scenario = copy.deepcopy(scenario)
    for key, value in faults.items():
        setattr(scenario.faults, key, value)
    run = simulate(build_closed_loop(scenario.validate(), controller))
    s = run.signals
    e1 = np.abs(s["leg_lengths"] - s["desired_leg_lengths"])
    final = s["time"] >= s["time"][-1] - 1.0 + 1e-9
    out = {"status": run.status, "final_1s_error_m": float(e1[final].mean())
           if run.status == "ok" else None}
    if "pose_estimate" in s and run.status == "ok":
        # With sensor faults the estimate at step k is the pose of the measurement of step
        # k - 1 (see FaultsConfig): compare it with the true pose it was measured at.
        index = run.loop.gsp.platform_position_indices
        lag = 1 if "measured_leg_lengths" in s else 0
        true = s["plant_state"][:len(s["time"]) - lag, index[4:]]
        error = np.linalg.norm(s["pose_estimate"][lag:, :3] - true, axis=1)
        out["fk_position_error_rms_m"] = float(np.sqrt(np.mean(error[1:] ** 2)))
    return out, s, run


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", default="results/faults")
    args = parser.parse_args()
    out = files.writable_folder(args.out, "--out")
    scenario = load_scenario("complex_trajectory")
    results: dict[str, dict[str, Any]] = {"noise": {}, "quantization": {}, "failed_leg": {}}
    traces = {}
    for name in PAPER_CONTROLLERS:
        clean, _, _ = _run(scenario, name)
        results["noise"][name] = {"0": clean}
        results["quantization"][name] = {"0": clean}
        for level in LEVELS:
            results["noise"][name][f"{level:g}"], _, _ = _run(
                scenario, name, sensor_noise_std=level)
            results["quantization"][name][f"{level:g}"], _, _ = _run(
                scenario, name, sensor_resolution=level)
        failed, signals, run = _run(scenario, name, failed_leg=FAILED_LEG,
                                    failed_time=FAILED_AT)
        index = run.loop.gsp.platform_position_indices
        position_error = np.linalg.norm(signals["plant_state"][:, index[4:]]
                                        - signals["desired_pose"][:, :3], axis=1)
        failed["max_position_error_after_m"] = float(
            position_error[signals["time"] >= FAILED_AT].max()) if len(position_error) else None
        failed["message"] = str(run.failure) if run.failure else ""
        results["failed_leg"][name] = failed
        traces[name] = (signals["time"], position_error)
        print(f"{name:<20} clean {clean['final_1s_error_m']:.2e} m; noise 1e-3: "
              f"{results['noise'][name]['0.001']['final_1s_error_m']}; failed leg: "
              f"{failed['status']}", flush=True)
    files.write_json(out / "fault_study.json", results)
    _figures(results, traces, out)
    print(f"wrote {out}/fault_study.json, fault_noise.png, fault_fk.png, fault_failed_leg.png")


def _same(a: list[float | None], b: list[float | None], rtol: float = 0.05) -> bool:
    """Whether two curves would be drawn on top of each other (every point within ``rtol``;
    a missing point only where the other is missing too)."""
    x = np.array([np.nan if v is None else v for v in a], dtype=float)
    y = np.array([np.nan if v is None else v for v in b], dtype=float)
    both = np.isfinite(x) & np.isfinite(y)
    return bool(both.any() and np.array_equal(np.isfinite(x), np.isfinite(y))
                and np.allclose(x[both], y[both], rtol=rtol, atol=0.0))


def _curves(ax: "Axes", levels: list[float],
            series: list[tuple[str, list[float | None]]]) -> None:
    """One controller's curve per ``(name, values)`` in the order given; a curve a later one
    would hide is drawn wider, with larger markers, and its legend entry says which hides it."""
    for i, (name, values) in enumerate(series):
        entry = resolve_controller(name)
        above = [resolve_controller(n).label for n, v in series[i + 1:] if _same(values, v)]
        label = entry.label + (f" (under {', '.join(above)})" if above else "")
        ax.loglog(levels, [np.nan if v is None else v for v in values], "o-",
                  color=entry.color, label=label, lw=1.5 + 2.5 * len(above),
                  markersize=6 + 5 * len(above))


def noise_figure(results: dict) -> "Figure":
    """fault_noise.png: each controller's tracking error against the sensor noise and the
    encoder resolution (dotted: its fault-free run)."""
    fig, axes = plt.subplots(1, 2, figsize=(11, 4), sharey=True)
    for ax, kind, label in ((axes[0], "noise", "sensor noise σ (m)"),
                            (axes[1], "quantization", "encoder resolution (m)")):
        _curves(ax, LEVELS, [(name, [results[kind][name][f"{lv:g}"]["final_1s_error_m"]
                                     for lv in LEVELS]) for name in PAPER_CONTROLLERS])
        for name in PAPER_CONTROLLERS:
            ax.axhline(results[kind][name]["0"]["final_1s_error_m"],
                       color=resolve_controller(name).color, lw=0.6, ls=":")
        ax.loglog(LEVELS, LEVELS, "k--", lw=0.8, label="error = σ")
        ax.set(xlabel=label, title=f"tracking error against {kind}")
        ax.grid(True, which="both", lw=0.3)
    axes[0].set_ylabel("mean |e1| over the final 1 s (m)")
    axes[0].legend(fontsize=8)
    fig.suptitle("Case 2 with faulty leg sensors (dotted: the fault-free run)")
    fig.tight_layout()
    return fig


def fk_figure(results: dict) -> "Figure":
    """fault_fk.png: the FK estimate's position error against the sensor noise (the two
    controllers that estimate the pose)."""
    fig, ax = plt.subplots(figsize=(6, 4))
    _curves(ax, LEVELS, [(name, [results["noise"][name][f"{lv:g}"].get("fk_position_error_rms_m")
                                 for lv in LEVELS])
                         for name in ("finite_time_smc", "finite_time_smc_sat")])
    ax.loglog(LEVELS, LEVELS, "k--", lw=0.8, label="error = σ")
    ax.set(xlabel="sensor noise σ (m)", ylabel="FK estimate position error, RMS (m)",
           title="FK estimate in the loop against sensor noise")
    ax.grid(True, which="both", lw=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def failed_leg_figure(results: dict, traces: dict) -> "Figure":
    """fault_failed_leg.png: each controller's position error after a leg's force drops."""
    fig, ax = plt.subplots(figsize=(8, 4))
    for name in PAPER_CONTROLLERS:
        entry = resolve_controller(name)
        t, error = traces[name]
        ax.semilogy(t, 1e3 * error + 1e-6, color=entry.color,
                    label=f"{entry.label} ({results['failed_leg'][name]['status']})")
    ax.axvline(FAILED_AT, color="k", ls=":", lw=0.8)
    ax.set(xlabel="t (s)", ylabel="|p - p_d| (mm)",
           title=f"Case 2, leg {FAILED_LEG}'s force zero from t = {FAILED_AT:g} s")
    ax.grid(True, which="both", lw=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def _figures(results: dict, traces: dict, out: Path) -> None:
    """The study's three figures in ``out``."""
    for name, fig in (("fault_noise.png", noise_figure(results)),
                      ("fault_fk.png", fk_figure(results)),
                      ("fault_failed_leg.png", failed_leg_figure(results, traces))):
        files.save_figure(fig, out / name, dpi=110)
        plt.close(fig)


if __name__ == "__main__":
    main()
