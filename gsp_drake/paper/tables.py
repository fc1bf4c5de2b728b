"""The paper's Tables 2 and 3 (Case 2) beside ours, as Markdown and CSV."""

import csv
import io
from pathlib import Path
from typing import Any

import numpy as np

from gsp_drake import files
from gsp_drake.control.registry import resolve_controller
from gsp_drake.paper.names import (
    PAPER_CONTROLLERS,
    PAPER_TABLE2_CONVERGENCE,
    PAPER_TABLE2_ERROR,
    PAPER_TABLE3_EFFORT,
)

# The marks of a missing cell: each says one thing (the caption explains them).
NO_PAPER_VALUE = "–"  # the paper gives no value
NEVER_SETTLES = "n/s"  # our leg never settles: it has no convergence time (nor its mean)
NOT_MEASURED = "n/a"  # our run has no such value (it failed)
CAPTION_MARKS = (f"{NO_PAPER_VALUE} where the paper gives no value; {NEVER_SETTLES}: the leg "
                 "never settles (its error never stays below twice its final-second average for "
                 "100 steps), so "
                 f"it has no convergence time and the mean has none either; {NOT_MEASURED}: "
                 "not measured (the run failed).")


def _cell(value: float | None, digits: int = 3, missing: str = NO_PAPER_VALUE) -> str:
    """A table cell: the value to ``digits`` digits, or ``missing`` (what its absence means)."""
    return missing if value is None else f"{value:.{digits}g}"


def _missing(source: str, key: str) -> str:
    """What a missing value of ``source`` ("ours" or "paper") in section ``key`` means."""
    if source == "paper":
        return NO_PAPER_VALUE
    return NEVER_SETTLES if key == "convergence_steps" else NOT_MEASURED


def write_tables(metrics: dict[str, dict[str, dict[str, Any]]], out_dir: str | Path) -> None:
    """Table 2 and Table 3 equivalents (Case 2) as Markdown and CSV, paper beside ours."""
    out_dir = Path(out_dir)
    case = metrics["complex_trajectory"]
    rows: list[dict[str, Any]] = []
    for name in PAPER_CONTROLLERS:
        m = case[name]
        rows.append({
            "method": resolve_controller(name).label,
            "avg_error_m_ours": m["average_tracking_error_m"],
            "avg_error_m_paper": PAPER_TABLE2_ERROR.get(name),
            "convergence_steps_ours": m["convergence_time_steps"],
            "convergence_steps_paper": PAPER_TABLE2_CONVERGENCE.get(name),
            "effort_N2s_ours": m["control_effort_N2s"],
            "effort_N2s_paper": PAPER_TABLE3_EFFORT.get(name),
            "force_total_variation_N": m["force_total_variation_N"],
        })
    md = ["# Case 2 (complex trajectory): Table 2 and Table 3 equivalents", "",
          "Ours: `gsp-drake reproduce`; paper: Jing & Yu 2025, Tables 2-3. One column per "
          "leg. " + CAPTION_MARKS, ""]
    sections = (("Table 2: average tracking error over the final 1 s (m)", "avg_error_m", 3),
                ("Table 2: convergence time (steps of 1 ms)", "convergence_steps", 4),
                ("Table 3: control effort ∫f² dt (N² s)", "effort_N2s", 4))
    header = "| method | source | " + " | ".join(f"leg {k}" for k in range(1, 7)) + " | mean |"
    rule = "|---|---|" + "---|" * 7
    for title, key, digits in sections:
        md += [f"## {title}", "", header, rule]
        for r in rows:
            for source in ("ours", "paper"):
                values = r[f"{key}_{source}"]
                if values is None:
                    if source == "paper":
                        continue
                    values = [None] * 6
                known = [v for v in values if v is not None]
                mean = float(np.mean(known)) if len(known) == 6 else None
                missing = _missing(source, key)
                md.append(f"| {r['method']} | {source} | "
                          + " | ".join(_cell(v, digits, missing) for v in values)
                          + f" | {_cell(mean, digits, missing)} |")
        md.append("")
    md += ["## Chattering: total variation of each force Σ|f[k+1] - f[k]| (N)", "",
           "| method | " + " | ".join(f"leg {k}" for k in range(1, 7)) + " |",
           "|---|" + "---|" * 6]
    md += [f"| {r['method']} | "
           + " | ".join(_cell(v, 4, NOT_MEASURED) for v in r["force_total_variation_N"])
           + " |"
           for r in rows]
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
