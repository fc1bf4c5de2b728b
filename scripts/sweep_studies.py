"""The README's studies at scale: runs the shipped sweep specs on Dask (``gsp-drake sweep``,
resumed if already run) and draws their figures, and measures when a learned FK guess
matters as the workspace grows.

    python scripts/sweep_studies.py --out results/studies [--workers 2]

1. robustness map: Case 3 over mass scale x step force, every controller, final-second error
   against 1 mm;
2. the paper's failed claims: step rejection (d0 x step force), saturation (δ), effort
   (time step x d0);
3. FK guesses (home, MLP, SVR trained on the default workspace) as the workspace grows.
"""

import argparse
import json
from pathlib import Path
from typing import TYPE_CHECKING

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.ticker import NullFormatter  # noqa: E402

from gsp_drake import files  # noqa: E402
from gsp_drake.control.registry import resolve_controller  # noqa: E402
from gsp_drake.geometry import GspGeometry  # noqa: E402
from gsp_drake.kinematics import ForwardKinematics, Workspace, inverse_kinematics  # noqa: E402
from gsp_drake.kinematics.initializers import load_or_train  # noqa: E402
from gsp_drake.kinematics.poses import rpy_quaternion  # noqa: E402
from gsp_drake.kinematics.rotations import rotation_angle_between  # noqa: E402
from gsp_drake.kinematics.workspace import is_admissible  # noqa: E402
from gsp_drake.paper.names import PAPER_CONTROLLERS  # noqa: E402
from gsp_drake.sweeps import sweep  # noqa: E402

if TYPE_CHECKING:
    from matplotlib.figure import Figure

LIMIT_M = 1e-3


def _rows(name: str, out: Path, workers: int | None) -> list[dict]:
    results = sweep.run_sweep(name, out / name, workers=workers)
    return sweep.read_results(results)


def _value(row: dict, key: str = "average_tracking_error_m") -> float:
    return float(row[key]) if row["status"] == "ok" and row[key] != "" else np.nan


def _z(cell: str) -> float:
    return json.loads(cell)[2]


def robustness(rows: list[dict], out: Path) -> dict:
    masses = sorted({float(r["uncertainty.mass_scale"]) for r in rows})
    steps = sorted({_z(r["disturbance.step_force"]) for r in rows})
    fig, axes = plt.subplots(1, len(PAPER_CONTROLLERS), figsize=(17, 3.8), sharey=True)
    summary = {}
    for ax, name in zip(axes, PAPER_CONTROLLERS):
        grid = np.full((len(steps), len(masses)), np.nan)
        for r in rows:
            if r["controller"] == name:
                grid[steps.index(_z(r["disturbance.step_force"])),
                     masses.index(float(r["uncertainty.mass_scale"]))] = _value(r)
        image = ax.imshow(np.log10(grid * 1e3), origin="lower", aspect="auto",
                          cmap="viridis", vmin=-2, vmax=2)
        for i in range(len(steps)):
            for j in range(len(masses)):
                ok = grid[i, j] < LIMIT_M
                ax.text(j, i, "✓" if ok else ("✗" if np.isfinite(grid[i, j]) else "div"),
                        ha="center", va="center", color="w" if not ok else "k", fontsize=9)
        ax.set_xticks(range(len(masses)), [f"{m:g}" for m in masses])
        ax.set_yticks(range(len(steps)), [f"{s:g}" for s in steps])
        ax.set(xlabel="plant mass scale", title=resolve_controller(name).label)
        summary[name] = {"below_1mm": int(np.sum(grid < LIMIT_M)), "cells": grid.size,
                         "errors_m": grid.tolist()}
    axes[0].set_ylabel("step force z (N)")
    fig.colorbar(image, ax=axes, label="log10 final-second error (mm)")
    fig.suptitle("Robustness map, Case 3: ✓ final-second error below 1 mm")
    files.save_figure(fig, out / "study_robustness.png", dpi=110, bbox_inches="tight")
    plt.close(fig)
    return {"masses": masses, "step_forces_N": steps, "controllers": summary}


def step_rejection_figure(rows: list[dict]) -> tuple["Figure", dict]:
    """The step-rejection study's figure (error against d0, a line per step force; the x
    ticks at the grid's d0 values, plain numbers, no minor labels to overlap them) and its
    table."""
    d0s = sorted({float(r["controller.d0"]) for r in rows})
    steps = sorted({_z(r["disturbance.step_force"]) for r in rows})
    fig, ax = plt.subplots(figsize=(7, 4.2))
    table = {}
    for step in steps:
        mine = sorted((float(r["controller.d0"]), _value(r)) for r in rows
                      if _z(r["disturbance.step_force"]) == step)
        ax.loglog([m[0] for m in mine], [m[1] for m in mine], "o-", label=f"step {step:g} N")
        table[f"{step:g}"] = {f"{d:g}": v for d, v in mine}
    ax.axhline(LIMIT_M, color="k", ls=":", lw=0.8)
    ax.set_xticks(d0s, [f"{d:g}" for d in d0s])
    ax.xaxis.set_minor_formatter(NullFormatter())
    ax.set(xlabel="switching gain d0", ylabel="final-second tracking error (m)",
           title="Claim: the proposed controller rejects the Case 3 step")
    ax.grid(True, which="both", lw=0.3)
    ax.legend(fontsize=8)
    return fig, {"d0": d0s, "error_m_by_step_then_d0": table}


def step_rejection(rows: list[dict], out: Path) -> dict:
    """study_step_rejection.png (see ``step_rejection_figure``); returns its table."""
    fig, summary = step_rejection_figure(rows)
    files.save_figure(fig, out / "study_step_rejection.png", dpi=110, bbox_inches="tight")
    plt.close(fig)
    return summary


def saturation(rows: list[dict], out: Path) -> dict:
    deltas = sorted(float(r["controller.delta"]) for r in rows)
    by = {float(r["controller.delta"]): r for r in rows}
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    tv = [_value(by[d], "force_total_variation_N") for d in deltas]
    err = [_value(by[d]) for d in deltas]
    axes[0].loglog(deltas, tv, "o-", color=resolve_controller("finite_time_smc_sat").color)
    axes[0].set(xlabel="saturation boundary δ", ylabel="force total variation (N)",
                title="chattering")
    axes[1].loglog(deltas, err, "o-", color=resolve_controller("finite_time_smc_sat").color)
    axes[1].set(xlabel="saturation boundary δ", ylabel="final-second tracking error (m)",
                title="tracking")
    for a in axes:
        a.grid(True, which="both", lw=0.3)
    fig.suptitle("Claim: saturated switching removes the chattering (Case 2)")
    fig.tight_layout()
    files.save_figure(fig, out / "study_saturation.png", dpi=110)
    plt.close(fig)
    return {"delta": deltas, "force_total_variation_N": tv, "error_m": err}


def effort(rows: list[dict], out: Path) -> dict:
    steps = sorted({float(r["time_step"]) for r in rows})
    d0s = sorted({float(r["controller.d0"]) for r in rows})
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    table = {}
    for h in steps:
        mine = sorted((float(r["controller.d0"]), _value(r, "control_effort_N2s"), _value(r))
                      for r in rows if float(r["time_step"]) == h)
        axes[0].loglog([m[0] for m in mine], [m[1] for m in mine], "o-",
                       label=f"time step {1e3 * h:g} ms")
        axes[1].loglog([m[0] for m in mine], [m[2] for m in mine], "o-")
        table[f"{h:g}"] = {f"{m[0]:g}": {"effort_N2s": m[1], "error_m": m[2]} for m in mine}
    axes[0].axhline(1830, color=resolve_controller("linear_smc").color, ls="--", lw=1,
                    label="LSM (1830 N²s)")
    axes[0].axhline(188, color="k", ls=":", lw=1, label="the paper's Prop SM (188 N²s)")
    axes[0].set(xlabel="switching gain d0", ylabel="control effort per leg (N² s)",
                title="effort")
    axes[1].set(xlabel="switching gain d0", ylabel="final-second tracking error (m)",
                title="tracking")
    axes[0].legend(fontsize=7)
    for a in axes:
        a.grid(True, which="both", lw=0.3)
    fig.suptitle("Claim: the proposed controller spends less than LSM (Case 2)")
    fig.tight_layout()
    files.save_figure(fig, out / "study_effort.png", dpi=110)
    plt.close(fig)
    return {"time_step_s": steps, "d0": d0s, "by_time_step_then_d0": table}


def fk_guesses(out: Path, points: int = 400, seed: int = 3) -> dict:
    """True-pose rate and LM iterations of the three guesses (the learned ones trained on the
    default ±8 cm / ±8° workspace) as the sampled workspace grows."""
    geometry = GspGeometry.default()
    solvers = {kind: ForwardKinematics(geometry, load_or_train(kind, geometry))
               for kind in ("home", "mlp", "svr")}
    scales = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]
    base = Workspace()
    rng = np.random.default_rng(seed)
    results: dict[str, dict[str, list[float]]] = {
        kind: {"true_pose_share": [], "iterations_median": []} for kind in solvers}
    used = []
    for scale in scales:
        workspace = Workspace(translation_xy=base.translation_xy * scale,
                              translation_z=base.translation_z * scale,
                              rotation_deg=base.rotation_deg * scale, stroke_margin=0.0,
                              max_condition=1e6)
        limits = np.array([workspace.translation_xy, workspace.translation_xy,
                           workspace.translation_z])
        p = geometry.home_position + rng.uniform(-1, 1, (20 * points, 3)) * limits
        rpy = rng.uniform(-1, 1, (20 * points, 3)) * np.deg2rad(workspace.rotation_deg)
        q = rpy_quaternion(rpy[:, 0], rpy[:, 1], rpy[:, 2])
        keep = is_admissible(geometry, workspace, p, q)  # inside the stroke
        p, q = p[keep][:points], q[keep][:points]
        used.append(int(len(p)))
        r = inverse_kinematics(geometry, p, q)
        for kind, fk in solvers.items():
            result = fk.solve(r)
            with np.errstate(invalid="ignore"):
                true = result.converged & (np.linalg.norm(result.position - p, axis=1) < 1e-6) \
                    & (rotation_angle_between(result.quaternion, q) < 1e-6)
            results[kind]["true_pose_share"].append(float(true.mean()))
            results[kind]["iterations_median"].append(float(np.median(result.iterations)))
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    labels = [f"±{8 * s:g} cm\n±{8 * s:g}°" for s in scales]
    for kind in solvers:
        axes[0].plot(scales, [100 * v for v in results[kind]["true_pose_share"]], "o-",
                     label=kind)
        axes[1].plot(scales, results[kind]["iterations_median"], "o-", label=kind)
    for a in axes:
        a.set_xticks(scales, labels, fontsize=8)
        a.grid(True, lw=0.3)
        a.axvline(1.0, color="k", ls=":", lw=0.8)
    axes[0].set(ylabel="solves landing on the true pose (%)",
                title="true pose (learned guesses trained at ±8 cm/±8°)")
    axes[1].set(ylabel="LM iterations, median", title="iterations")
    axes[0].legend()
    fig.suptitle("When does a learned FK guess matter? Poses within the stroke")
    fig.tight_layout()
    files.save_figure(fig, out / "study_fk_guesses.png", dpi=110)
    plt.close(fig)
    return {"workspace_scale": scales, "poses": used, **results}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", default="results/studies")
    parser.add_argument("--workers", type=int, default=None)
    args = parser.parse_args()
    out = files.writable_folder(args.out, "--out")
    summary = {
        "robustness": robustness(_rows("robustness", out, args.workers), out),
        "step_rejection": step_rejection(_rows("claim_step_rejection", out, args.workers),
                                         out),
        "saturation": saturation(_rows("claim_saturation", out, args.workers), out),
        "effort": effort(_rows("claim_effort", out, args.workers), out),
        "fk_guesses": fk_guesses(out),
    }
    files.write_json(out / "studies.json", summary)
    print(json.dumps({k: v for k, v in summary.items() if k != "robustness"}, indent=1))
    print({name: s["below_1mm"] for name, s in summary["robustness"]["controllers"].items()})


if __name__ == "__main__":
    main()
