"""``gsp-drake workspace``: a platform's workspace, dexterity, singularities, force and
stiffness margins (``gsp_drake.paper.workspace_report.write_outputs``)."""

import argparse
from typing import Any

from gsp_drake.cli.common import (
    Subparsers,
    add_verbose_argument,
    finish,
    given,
    positive_float,
    print_json,
)
from gsp_drake.errors import refusing


def add_parser(sub: Subparsers) -> argparse.ArgumentParser:
    """Adds ``workspace`` to the CLI's sub-commands."""
    parser = sub.add_parser("workspace", help="a platform's workspace, dexterity, "
                            "singularities, force and stiffness margins")
    parser.add_argument("--geometry", metavar="FILE",
                        help="geometry YAML (default: Table 1)")
    parser.add_argument("--out", required=True, metavar="DIR",
                        help="the folder of workspace.json, workspace_slices.png, "
                             "workspace.html")
    parser.add_argument("--leg-stiffness", type=positive_float, default=None,
                        metavar="N_PER_M", help="each leg's axial stiffness (default 1e6)")
    add_verbose_argument(parser, "summary (workspace.json without its grid)")
    return finish(parser, run)


def run(args: argparse.Namespace) -> int:
    """Writes the study and prints its key numbers (the whole summary with --verbose)."""
    from gsp_drake import files
    from gsp_drake.geometry import GspGeometry
    from gsp_drake.paper import workspace_report

    with refusing():
        geometry = GspGeometry.from_yaml(args.geometry) if args.geometry else \
            GspGeometry.default()
        files.writable_folder(args.out)
    summary = workspace_report.write_outputs(geometry, args.out,
                                             **given(leg_stiffness=args.leg_stiffness))
    if args.verbose:
        print_json({k: v for k, v in summary.items() if k != "grid"})
    else:
        print(short_summary(summary))
    print(f"wrote {args.out}/workspace.json, workspace_slices.png, workspace.html")
    return 0


def short_summary(summary: dict[str, Any]) -> str:
    """workspace.json's key numbers in a few lines, and its warnings."""
    box = " x ".join(f"{2e3 * half:.0f}" for half in summary["largest_box_half_widths_m"])
    singular = summary["nearest_singular_pose_to_home"]
    lines = [
        f"translation workspace {summary['translation_volume_m3']:.4f} m³; largest sphere "
        f"radius {1e3 * summary['largest_sphere_radius_m']:.0f} mm, box {box} mm; "
        f"orientation volume {summary['orientation_volume_rad3']:.3f} rad³",
        f"home condition number {summary['home_condition_number']:.3g}; nearest singular pose "
        f"to home at distance {singular['distance']:.3g}",
        f"least force capacity {summary['min_force_capacity_N']:.0f} N, moment "
        f"{summary['min_moment_capacity_Nm']:.0f} N m (legs at {summary['max_leg_force_N']:g}"
        f" N); least stiffness {summary['min_stiffness_eigenvalue_N_per_m']:.3g} N/m",
    ]
    lines += [f"warning: {w}" for w in summary.get("warnings", [])]
    return "\n".join(lines)
