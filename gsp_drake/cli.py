"""The ``gsp-drake`` command line."""

import argparse
import sys
from pathlib import Path


def _fk_benchmark(args):
    from gsp_drake import fk_study

    print(f"Case 4: forward kinematics over {args.points} random workspace poses")
    study = fk_study.run_study(points=args.points, seed=args.seed,
                               scipy_points=args.scipy_points)
    out = fk_study.write_outputs(study, args.out)
    print(fk_study.format_table(study))
    print(f"wrote {out / 'fk_study.json'}, {out / 'fk_study.png'}, {out / 'fk_study.txt'}")


def _generate_model(args):
    from gsp_drake.geometry import GspGeometry
    from gsp_drake.model import DEFAULT_SDF, write_sdf

    geometry = GspGeometry.from_yaml(args.geometry) if args.geometry else GspGeometry.default()
    out = Path(args.out) if args.out else DEFAULT_SDF
    write_sdf(geometry, out)
    print(f"wrote {out}")


def _positive_int(text):
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {text}")
    return value


def build_parser():
    parser = argparse.ArgumentParser(prog="gsp-drake", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    fk = sub.add_parser("fk-benchmark", help="Case 4: the forward-kinematics study")
    fk.add_argument("--points", type=_positive_int, default=2000)
    fk.add_argument("--scipy-points", type=_positive_int, default=None,
                    help="how many of the points to also solve with scipy (default: all)")
    fk.add_argument("--seed", type=int, default=1)
    fk.add_argument("--out", default="results")
    fk.set_defaults(run=_fk_benchmark)
    gen = sub.add_parser("generate-model", help="write the SDF model generated from a geometry")
    gen.add_argument("--geometry", help="geometry YAML (default: models/gsp_table1.yaml)")
    gen.add_argument("--out", help="SDF path (default: models/gough_stewart.sdf)")
    gen.set_defaults(run=_generate_model)
    return parser


def main(argv=None):
    args = build_parser().parse_args(argv)
    try:
        args.run(args)
    except ValueError as error:
        print(f"gsp-drake: error: {error}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
