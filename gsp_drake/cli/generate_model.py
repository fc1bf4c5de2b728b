"""``gsp-drake generate-model``: the SDF model generated from a geometry
(``gsp_drake.model.sdf.write_sdf``)."""

import argparse
from pathlib import Path

from gsp_drake.cli.common import Subparsers, finish
from gsp_drake.errors import refusing


def add_parser(sub: Subparsers) -> argparse.ArgumentParser:
    """Adds ``generate-model`` to the CLI's sub-commands."""
    parser = sub.add_parser("generate-model",
                            help="write the SDF model generated from a geometry")
    parser.add_argument("--geometry", help="geometry YAML (default: models/gsp_table1.yaml)")
    parser.add_argument("--out", help="SDF path (default: models/gough_stewart.sdf)")
    return finish(parser, run)


def run(args: argparse.Namespace) -> int:
    """Writes the SDF and says where."""
    from gsp_drake import files
    from gsp_drake.geometry import GspGeometry
    from gsp_drake.model.sdf import default_sdf_path, write_sdf

    with refusing():
        geometry = GspGeometry.from_yaml(args.geometry) if args.geometry else \
            GspGeometry.default()
        out = Path(args.out) if args.out else default_sdf_path()
        files.writable_folder(out.parent, "--out's folder")
    write_sdf(geometry, out)
    source = args.geometry or "Table 1 (models/gsp_table1.yaml)"
    print(f"wrote {out}: the SDF model (base, platform, six two-section legs) of the geometry "
          f"{source}")
    return 0
