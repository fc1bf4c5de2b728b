"""The paper's Tables 2 and 3 (Case 2) beside ours, as Markdown and CSV."""

import csv
import io
from pathlib import Path

from gsp_drake import files
from gsp_drake.control.registry import CONTROLLERS
from gsp_drake.study.paper import (
    PAPER_TABLE2_CONVERGENCE,
    PAPER_TABLE2_ERROR,
    PAPER_TABLE3_EFFORT,
)


def _fmt(values, digits=3):
    return " ".join(f"{v:.{digits}g}" if v is not None else "–" for v in values)


def write_tables(metrics, out_dir):
    """Table 2 and Table 3 equivalents (Case 2) as Markdown and CSV, paper beside ours."""
    out_dir = Path(out_dir)
    case = metrics["complex_trajectory"]
    rows = []
    for name, entry in CONTROLLERS.items():
        m = case[name]
        rows.append({
            "method": entry.label,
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
    files.write_text(out_dir / "tables.md", "\n".join(md) + "\n")
    handle = io.StringIO(newline="")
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
    files.write_text(out_dir / "tables.csv", handle.getvalue())
