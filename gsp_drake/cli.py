"""The ``gsp-drake`` command line."""

import argparse
import contextlib
import json
import sys
import time
from pathlib import Path

import numpy as np
from pydrake.geometry import Meshcat
from tqdm import tqdm

from gsp_drake import files
from gsp_drake.control.registry import CONTROLLERS, controller_names, make_controller
from gsp_drake.geometry import GspGeometry
from gsp_drake.model.sdf import default_sdf_path, write_sdf
from gsp_drake.simulation.closed_loop import build_closed_loop, simulate
from gsp_drake.simulation.scenarios import load_scenario, scenario_names
from gsp_drake.study import (
    cases,
    fk_report,
    fk_study,
    plots,
    replay,
    sweep,
    tables,
    workspace_report,
)
from gsp_drake.study.paper import CASES


class RunDivergedError(Exception):
    """A simulated run that diverged: a result, reported in one line with exit status 1."""


class RefusedError(Exception):
    """A user's input refused before any work: one line, exit status 2."""


@contextlib.contextmanager
def refusals():
    """Checks of the user's input: a ValueError inside is a refusal. Outside these blocks a
    ValueError is a bug and gets its traceback."""
    try:
        yield
    except ValueError as error:
        raise RefusedError(str(error)) from None


def _fk_benchmark(args):
    with refusals():
        files.writable_folder(args.out)
    print(f"Case 4: forward kinematics over {args.points} random workspace poses")
    study = fk_study.run_study(points=args.points, seed=args.seed,
                               scipy_points=args.scipy_points)
    out = fk_report.write_outputs(study, args.out)
    print(fk_report.format_table(study))
    print(f"wrote {out / 'fk_study.json'}, {out / 'fk_study.png'}, {out / 'fk_study.txt'}")


def _simulate(args):
    meshcat, rate = None, args.realtime
    with refusals():
        scenario = load_scenario(args.scenario)
        controller = make_controller(args.controller)
        out = files.writable_folder(args.out)
        if args.meshcat:
            meshcat = Meshcat()
            rate = 1.0 if rate is None else rate
        # Building refuses what only the Diagram can check (a trajectory past the stroke).
        loop = build_closed_loop(scenario, controller, meshcat=meshcat)
    if meshcat is not None:
        print(f"Meshcat: open {meshcat.web_url()} to watch the run (paced at {rate:g}x real "
              "time)", flush=True)
    print(f"simulating {scenario.name} with {args.controller} ({scenario.duration} s) ...")
    run = simulate(loop, realtime_rate=rate)
    metrics, signals = cases.run_metrics(run)
    name = f"{scenario.name}_{args.controller}"
    cases.save_run(out, name, metrics, signals)
    if args.html:
        replay.write_replay(run, out / "replay.html")
        print(f"wrote {out / 'replay.html'} (opens offline in a browser)")
    if metrics["status"] != "ok":
        raise RunDivergedError(f"the run diverged at t = {metrics['diverged_at_s']:.4f} s "
                          f"({metrics['signal']}): {metrics['message']}; wrote "
                          f"{out / (name + '.json')} (status, no metrics) and the signals up "
                          "to then")
    plots.plot_run(signals, out / f"{name}.png", f"{scenario.name}: {args.controller}")
    print(json.dumps(metrics, indent=1))
    print(f"wrote {out / (name + '.json')}, {out / (name + '.npz')}, {out / (name + '.png')}")


def _reproduce(args):
    with refusals():
        out = files.writable_folder(args.out)
    start = time.perf_counter()
    metrics, signals, runs = {}, {}, {}
    done, written = [], []
    try:
        _reproduce_runs(metrics, signals, done, start, runs)
        files.write_json(out / "metrics.json", metrics)
        written.append("metrics.json")
        tables.write_tables(metrics, out)
        written.append("tables.md/csv")
        plots.write_figures(signals, out)
        written.append("fig05..fig14")
        if args.html:
            for case in ("complex_trajectory", "disturbance_step"):
                replay.write_replay(runs[case], out / f"replay_{case}.html")
                written.append(f"replay_{case}.html")
        print(f"[{time.perf_counter() - start:6.1f} s] Case 4: forward kinematics "
              f"({args.fk_points} points) ...", flush=True)
        fk = fk_study.run_study(points=args.fk_points, scipy_points=min(args.fk_points, 500),
                                log=lambda *_: None)
        fk_report.write_outputs(fk, out)
    except KeyboardInterrupt:
        total = len(CASES) * len(CONTROLLERS)
        print(f"gsp-drake: interrupted after {len(done)} of {total} runs"
              f"{' (' + ', '.join(done) + ')' if done else ''}; written to {out}: "
              f"{', '.join(written) or 'nothing'} (each file whole)", file=sys.stderr)
        raise SystemExit(130) from None
    print(fk_report.format_table(fk))
    print(f"[{time.perf_counter() - start:6.1f} s] wrote {out}/metrics.json, tables.md, "
          "tables.csv, fig05..fig14 PNGs, fk_study.*")


def _reproduce_runs(metrics, signals, done, start, runs):
    """The 15 runs; ``runs`` keeps each case's run of the proposed controller (replays)."""
    bar = tqdm(total=len(CASES) * len(CONTROLLERS), desc="reproduce", unit="run",
               file=sys.stderr, disable=None)
    with bar:
        for case in CASES:
            metrics[case], signals[case] = {}, {}
            for name in CONTROLLERS:
                bar.set_postfix_str(f"{case} / {name}")
                _reproduce_one(case, name, metrics, signals, done, start, runs)
                bar.update()


def _reproduce_one(case, name, metrics, signals, done, start, runs):
    run = cases.run_scenario(case, name)
    if name == "finite_time_smc":
        runs[case] = run
    m, s = cases.run_metrics(run)
    if m["status"] != "ok":
        raise RunDivergedError(f"{case} with {name} diverged: {m['message']}")
    metrics[case][name], signals[case][name] = m, s
    done.append(f"{case}/{name}")
    tqdm.write(f"[{time.perf_counter() - start:6.1f} s] {case:<19} {name:<20} avg error "
               f"{np.mean(m['average_tracking_error_m']):.2e} m, effort "
               f"{np.mean(m['control_effort_N2s']):8.1f} N²s, wall {m['sim_wall_time_s']:.2f} s")


def _sweep(args):
    with refusals():
        sweep.load_sweep(args.spec)  # every refusal before a worker starts
        files.writable_folder(args.out)
    results = sweep.run_sweep(args.spec, args.out, workers=args.workers,
                              scheduler=args.scheduler)
    rows = sweep.read_results(results)
    counts = {status: sum(r["status"] == status for r in rows)
              for status in ("ok", "diverged", "failed")}
    print(f"wrote {results} ({len(rows)} runs: {counts['ok']} ok, {counts['diverged']} "
          f"diverged, {counts['failed']} failed) and the plots beside it")


def _workspace(args):
    with refusals():
        geometry = GspGeometry.from_yaml(args.geometry) if args.geometry else \
            GspGeometry.default()
        files.writable_folder(args.out)
        if not args.leg_stiffness > 0:
            raise ValueError(f"--leg-stiffness must be positive, got {args.leg_stiffness}")
    summary = workspace_report.write_outputs(geometry, args.out, args.leg_stiffness)
    print(json.dumps({k: v for k, v in summary.items() if k != "grid"}, indent=1))
    print(f"wrote {args.out}/workspace.json, workspace_slices.png, workspace.html")


def _generate_model(args):
    with refusals():
        geometry = GspGeometry.from_yaml(args.geometry) if args.geometry else \
            GspGeometry.default()
        out = Path(args.out) if args.out else default_sdf_path()
        files.writable_folder(out.parent, "--out's folder")
    write_sdf(geometry, out)
    print(f"wrote {out}")


def _positive_float(text):
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a positive number, got {text}") from None
    if not (np.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"must be a positive number, got {text}")
    return value


def _positive_int(text):
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {text}")
    return value


class _Parser(argparse.ArgumentParser):
    """argparse with its refusals in one line (no usage block): ``gsp-drake: error: ...``."""

    def error(self, message):
        self.exit(2, f"gsp-drake: error: {self.prog.split()[-1]}: {message}\n")


def build_parser():
    parser = _Parser(prog="gsp-drake", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    fk = sub.add_parser("fk-benchmark", help="Case 4: the forward-kinematics study")
    fk.add_argument("--points", type=_positive_int, default=2000)
    fk.add_argument("--scipy-points", type=_positive_int, default=None,
                    help="how many of the points to also solve with scipy (default: all)")
    fk.add_argument("--seed", type=int, default=1)
    fk.add_argument("--out", default="results")
    fk.set_defaults(run=_fk_benchmark)
    sim = sub.add_parser("simulate", help="run one scenario with one controller")
    sim.add_argument("--scenario", required=True,
                     help=f"{' | '.join(scenario_names())} | a scenario YAML file")
    sim.add_argument("--controller", required=True, choices=controller_names())
    sim.add_argument("--out", default="results")
    sim.add_argument("--html", action="store_true",
                     help="also write OUT/replay.html, a self-contained Meshcat replay")
    sim.add_argument("--meshcat", action="store_true",
                     help="serve Meshcat during the run (prints the URL; paced at real time)")
    sim.add_argument("--realtime", type=_positive_float, default=None, metavar="RATE",
                     help="pace the run at RATE x real time")
    sim.set_defaults(run=_simulate)
    rep = sub.add_parser("reproduce", help="Cases 1-3 with all five controllers, and Case 4")
    rep.add_argument("--out", default="results")
    rep.add_argument("--fk-points", type=_positive_int, default=2000)
    rep.add_argument("--html", action="store_true",
                     help="also write Meshcat replays of the proposed controller in Cases 2, 3")
    rep.set_defaults(run=_reproduce)
    swp = sub.add_parser("sweep", help="a parameter sweep or Monte Carlo study on Dask")
    swp.add_argument("spec", help="a sweep spec (YAML), or a shipped one: robustness, "
                     "claim_step_rejection, claim_saturation, claim_effort")
    swp.add_argument("--out", required=True)
    swp.add_argument("--workers", type=_positive_int, default=None,
                     help="local worker processes (default: one per core)")
    swp.add_argument("--scheduler", default=None, metavar="ADDRESS",
                     help="an existing Dask scheduler (tcp://HOST:PORT) instead of a local "
                          "cluster")
    swp.set_defaults(run=_sweep)
    wsp = sub.add_parser("workspace", help="a platform's workspace, dexterity, singularities, "
                         "force and stiffness margins")
    wsp.add_argument("--geometry", help="geometry YAML (default: Table 1)")
    wsp.add_argument("--out", required=True)
    wsp.add_argument("--leg-stiffness", type=_positive_float,
                     default=workspace_report.LEG_STIFFNESS_N_PER_M, metavar="N_PER_M")
    wsp.set_defaults(run=_workspace)
    gen = sub.add_parser("generate-model", help="write the SDF model generated from a geometry")
    gen.add_argument("--geometry", help="geometry YAML (default: models/gsp_table1.yaml)")
    gen.add_argument("--out", help="SDF path (default: models/gough_stewart.sdf)")
    gen.set_defaults(run=_generate_model)
    return parser


def main(argv=None):
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as stop:  # argparse's refusal (status 2) or --help (0)
        return stop.code
    try:
        args.run(args)
    except RefusedError as error:  # a user's mistake, refused before running
        print(f"gsp-drake: error: {error}", file=sys.stderr)
        return 2
    except RunDivergedError as diverged:
        print(f"gsp-drake: {diverged}", file=sys.stderr)
        return 1
    except SystemExit as stop:
        return stop.code
    return 0


if __name__ == "__main__":
    sys.exit(main())
