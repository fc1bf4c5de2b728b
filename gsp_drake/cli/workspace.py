"""``gsp-drake workspace``: a platform's workspace, dexterity, singularities, force and
stiffness margins (``gsp_drake.paper.workspace_report.write_outputs``)."""

import argparse
import json

from gsp_drake.cli.common import Subparsers, finish, given, positive_float
from gsp_drake.errors import refusing


def add_parser(sub: Subparsers) -> argparse.ArgumentParser:
    """Adds ``workspace`` to the CLI's sub-commands."""
    parser = sub.add_parser("workspace", help="a platform's workspace, dexterity, "
                            "singularities, force and stiffness margins")
    parser.add_argument("--geometry", help="geometry YAML (default: Table 1)")
    parser.add_argument("--out", required=True)
    parser.add_argument("--leg-stiffness", type=positive_float, default=None,
                        metavar="N_PER_M", help="each leg's axial stiffness (default 1e6)")
    return finish(parser, run)


def run(args: argparse.Namespace) -> int:
    """Writes the study and prints its summary."""
    from gsp_drake import files
    from gsp_drake.geometry import GspGeometry
    from gsp_drake.paper import workspace_report

    with refusing():
        geometry = GspGeometry.from_yaml(args.geometry) if args.geometry else \
            GspGeometry.default()
        files.writable_folder(args.out)
    summary = workspace_report.write_outputs(geometry, args.out,
                                             **given(leg_stiffness=args.leg_stiffness))
    print(json.dumps({k: v for k, v in summary.items() if k != "grid"}, indent=1))
    print(f"wrote {args.out}/workspace.json, workspace_slices.png, workspace.html")
    return 0
