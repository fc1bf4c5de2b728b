"""The perceived-error table of the shipped manoeuvres (the README's): each through
``gsp-drake cue``'s own code (``cue_report.plan_cue`` and ``run_cue``: the cueing filter at
the default parameters, the closed loop with the default controller, the vestibular model of
the vehicle's and of the platform's actual motion), printed as markdown.

    python scripts/cue_table.py [--controller C] [--out DIR] [--manoeuvre NAME ...]

With ``--out``, each manoeuvre's outputs (cue.json, cue.npz, the figures) go to DIR/NAME/,
as ``gsp-drake cue NAME --out DIR/NAME`` writes them.
"""

import argparse
import sys
import time
from pathlib import Path

from gsp_drake.cueing import report as cue_report
from gsp_drake.cueing.motion_csv import MANOEUVRES, load_manoeuvre

AXES = "xyz"


def run_all(names, controller, out=None):
    """{name: cue.json's metrics} of each manoeuvre, printing progress to stderr."""
    results = {}
    for name in names:
        start = time.perf_counter()
        plan = cue_report.plan_cue(load_manoeuvre(name), name=name, controller=controller)
        result = cue_report.run_cue(plan)
        if out is not None:
            folder = Path(out) / name
            folder.mkdir(parents=True, exist_ok=True)
            cue_report.write_cue(result, folder)
        results[name] = result.metrics
        print(f"{name}: {result.metrics['status']}, {time.perf_counter() - start:.1f} s",
              file=sys.stderr, flush=True)
    return results


def _lag(value):
    return "–" if value is None else f"{value:+.2f}"


def perceived_table(results, *, key, unit, signal_key, title):
    """One markdown table: per manoeuvre and head axis, the vehicle's perceived signal (RMS
    of its departure from rest), the perceived error RMS / peak and the lag."""
    head = "| manoeuvre | " + " | ".join(
        f"{axis}: vehicle RMS | {axis}: error RMS / peak | {axis}: lag (s)" for axis in AXES)
    lines = [f"**{title}**", "", head + " |", "|---" * (1 + 3 * len(AXES)) + "|"]
    for name, m in results.items():
        if m["status"] != "ok":
            lines.append(f"| {name} | {m['status']}: {m.get('message', '')} |")
            continue
        cells = []
        for axis in AXES:
            row = m["perceived"][key][axis]
            cells += [f"{m['perceived_vehicle_rms'][signal_key][axis]:.3f}",
                      f"{row[f'rms_error_{unit}']:.3f} / {row[f'peak_error_{unit}']:.3f}",
                      _lag(row["lag_s"])]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def platform_table(results):
    lines = ["**The platform** (commanded by the filter, tracked by the loop)", "",
             "| manoeuvre | s | peak excursion x, y, z (mm) | peak roll, pitch, yaw (°) | "
             "min stroke margin (mm) | limit events | pose tracking max (mm / °) | "
             "perceived error, commanded pose: f RMS x, y, z (m/s²) |",
             "|---|---|---|---|---|---|---|---|"]
    for name, m in results.items():
        if m["status"] != "ok":
            continue
        actual = m["platform_actual"]
        events = sum(len(v) for v in m["events"].values())
        commanded = m["perceived_commanded"]["perceived_specific_force"]
        lines.append(
            f"| {name} | {m['duration_s']:g} | "
            + ", ".join(f"{1e3 * v:.0f}" for v in actual["peak_excursion_m"]) + " | "
            + ", ".join(f"{v:.1f}" for v in actual["peak_attitude_deg"]) + " | "
            f"{1e3 * min(m['margins']['min_stroke_margin_m']):.0f} | {events} | "
            f"{1e3 * m['pose_tracking']['max_position_error_m']:.2f} / "
            f"{m['pose_tracking']['max_attitude_error_deg']:.3f} | "
            + ", ".join(f"{commanded[a]['rms_error_m_s2']:.3f}" for a in AXES) + " |")
    return "\n".join(lines)


def main():
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--controller", default=cue_report.DEFAULT_CONTROLLER)
    parser.add_argument("--out", default=None, metavar="DIR")
    parser.add_argument("--manoeuvre", action="append", choices=MANOEUVRES, default=None)
    args = parser.parse_args()
    results = run_all(args.manoeuvre or MANOEUVRES, args.controller, args.out)
    print(perceived_table(results, key="perceived_specific_force", unit="m_s2",
                          signal_key="specific_force_m_s2",
                          title="Perceived specific force (m/s², otoliths)"))
    print()
    print(perceived_table(results, key="perceived_angular_velocity", unit="rad_s",
                          signal_key="angular_velocity_rad_s",
                          title="Perceived angular velocity (rad/s, semicircular canals)"))
    print()
    print(platform_table(results))


if __name__ == "__main__":
    main()
