"""Cases 1-3: running a scenario with a controller, its metrics, and the reproduction of the
paper's tables and figures (``gsp-drake simulate`` / ``gsp-drake reproduce``)."""

import csv
import json
from pathlib import Path

import numpy as np

from gsp_drake.metrics import tracking_metrics
from gsp_drake.scenarios import load_scenario
from gsp_drake.station import build_station, simulate

CASES = ("vertical_lift", "complex_trajectory", "disturbance_step")
CONTROLLER_ORDER = ("pd", "adaptive_pid", "linear_smc", "finite_time_smc",
                    "finite_time_smc_sat")
LABELS = {"pd": "PD", "adaptive_pid": "APID", "linear_smc": "LSM",
          "finite_time_smc": "Prop SM", "finite_time_smc_sat": "PropSat"}
# The paper's Tables 2 and 3 (Case 2), legs 1-6.
PAPER_TABLE2_ERROR = {
    "adaptive_pid": [0.0105, 0.0100, 0.0112, 0.0099, 0.0096, 0.0114],
    "pd": [0.0105, 0.0098, 0.0122, 0.0092, 0.0086, 0.0125],
    "finite_time_smc": [9.89e-4, 9.33e-4, 1.06e-3, 8.84e-4, 1.07e-3, 7.87e-4],
    "linear_smc": [7.70e-4, 8.03e-4, 7.17e-4, 7.69e-4, 7.41e-4, 7.26e-4],
}
PAPER_TABLE2_CONVERGENCE = {
    "adaptive_pid": [63, 64, 61, 66, 59, 54], "pd": [101, 107, 53, 63, 60, 44],
    "finite_time_smc": [198, 191, 186, 139, 166, 325],
    "linear_smc": [490, 264, 608, 485, 566, 513],
}
PAPER_TABLE3_EFFORT = {
    "adaptive_pid": [157.83, 164.24, 105.09, 70.81, 68.54, 104.82],
    "pd": [157.05, 163.37, 104.25, 70.62, 68.10, 103.77],
    "finite_time_smc": [180.68, 182.88, 186.74, 195.37, 195.14, 185.32],
    "linear_smc": [1810, 1810, 1830, 1840, 1850, 1830],
}


def platform_pose_from_state(gsp, states):
    """(p (N, 3), quaternion (N, 4)) of the platform from logged plant states."""
    start = gsp.platform.floating_positions_start()
    return states[:, start + 4:start + 7], states[:, start:start + 4]


def loop_gaps_from_state(gsp, states):
    """The largest loop-closure gap (m) of each logged plant state."""
    context = gsp.plant.CreateDefaultContext()
    nq = gsp.plant.num_positions()
    gaps = np.empty(len(states))
    for k, x in enumerate(states):
        gsp.plant.SetPositions(context, x[:nq])
        gaps[k] = gsp.loop_closure_gaps(context).max()
    return gaps


def run_case(scenario, controller):
    """Simulates; returns (metrics dict, signals dict)."""
    if isinstance(scenario, str):
        scenario = load_scenario(scenario)
    station = build_station(scenario, controller)
    run = simulate(station)
    s = run.signals
    e1 = s["leg_lengths"] - s["desired_leg_lengths"]
    metrics = tracking_metrics(s["time"], e1, s["leg_forces"], scenario.time_step)
    gaps = loop_gaps_from_state(station.gsp, s["plant_state"])
    p_true, q_true = platform_pose_from_state(station.gsp, s["plant_state"])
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
    })
    signals = dict(s)
    signals["true_position"], signals["true_quaternion"] = p_true, q_true
    signals["loop_gap"] = gaps
    return metrics, signals


def save_run(out_dir, name, metrics, signals):
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / f"{name}.json").write_text(json.dumps(metrics, indent=1) + "\n")
    np.savez_compressed(out_dir / f"{name}.npz", **signals)


def _fmt(values, digits=3):
    return " ".join(f"{v:.{digits}g}" if v is not None else "–" for v in values)


def write_tables(metrics, out_dir):
    """Table 2 and Table 3 equivalents (Case 2) as Markdown and CSV, paper beside ours."""
    out_dir = Path(out_dir)
    case = metrics["complex_trajectory"]
    rows = []
    for name in CONTROLLER_ORDER:
        m = case[name]
        rows.append({
            "method": LABELS[name],
            "avg_error_m_ours": m["average_tracking_error_m"],
            "avg_error_m_paper": PAPER_TABLE2_ERROR.get(name),
            "convergence_steps_ours": m["convergence_time_steps"],
            "convergence_steps_paper": PAPER_TABLE2_CONVERGENCE.get(name),
            "effort_N2s_ours": m["control_effort_N2s"],
            "effort_N2s_paper": PAPER_TABLE3_EFFORT.get(name),
            "force_total_variation_N": m["force_total_variation_N"],
        })
    md = ["# Case 2 (complex trajectory): Table 2 and Table 3 equivalents", "",
          "Legs 1-6. Ours: `gsp-drake reproduce`; paper: Jing & Yu 2025, Tables 2-3.", "",
          "## Table 2: average tracking error over the final 1 s (m)", "",
          "| method | ours | paper |", "|---|---|---|"]
    md += [f"| {r['method']} | {_fmt(r['avg_error_m_ours'])} | "
           f"{_fmt(r['avg_error_m_paper']) if r['avg_error_m_paper'] else '–'} |" for r in rows]
    md += ["", "## Table 2: convergence time (steps of 1 ms)", "", "| method | ours | paper |",
           "|---|---|---|"]
    md += [f"| {r['method']} | {_fmt(r['convergence_steps_ours'], 4)} | "
           f"{_fmt(r['convergence_steps_paper'], 4) if r['convergence_steps_paper'] else '–'} |"
           for r in rows]
    md += ["", "## Table 3: control effort ∫f² dt (N² s)", "", "| method | ours | paper |",
           "|---|---|---|"]
    md += [f"| {r['method']} | {_fmt(r['effort_N2s_ours'], 4)} | "
           f"{_fmt(r['effort_N2s_paper'], 4) if r['effort_N2s_paper'] else '–'} |" for r in rows]
    md += ["", "## Chattering: total variation of each force Σ|f[k+1] - f[k]| (N)", "",
           "| method | ours |", "|---|---|"]
    md += [f"| {r['method']} | {_fmt(r['force_total_variation_N'], 4)} |" for r in rows]
    (out_dir / "tables.md").write_text("\n".join(md) + "\n")
    with open(out_dir / "tables.csv", "w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(["table", "method", "source"] + [f"leg_{k}" for k in range(1, 7)])
        for r in rows:
            for table, key in (("average_error_m", "avg_error_m"),
                               ("convergence_steps", "convergence_steps"),
                               ("effort_N2s", "effort_N2s")):
                for source in ("ours", "paper"):
                    values = r[f"{key}_{source}"]
                    if values is not None:
                        writer.writerow([table, r["method"], source, *values])
