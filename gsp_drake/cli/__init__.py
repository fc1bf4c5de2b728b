"""The gsp-drake command line."""

import argparse
import contextlib
import json
import signal
import sys
import time
from pathlib import Path

import numpy as np
from pydrake.geometry import Meshcat
from tqdm import tqdm

from gsp_drake import files
from gsp_drake.calibration import report as calibration_report
from gsp_drake.cli import hardware as hardware_commands
from gsp_drake.control.registry import (
    CONTROLLERS,
    controller_names,
    make_controller,
    read_parameters_file,
)
from gsp_drake.cueing import report as cue_report
from gsp_drake.errors import ControllerFailure, shorten
from gsp_drake.geometry import GspGeometry
from gsp_drake.hardware.auth import write_key
from gsp_drake.hardware.over_lcm import simulate_over_lcm
from gsp_drake.metrics import run_metrics
from gsp_drake.model.sdf import default_sdf_path, write_sdf
from gsp_drake.paper import cases, fk_report, fk_study, tables, workspace_report
from gsp_drake.paper import figures as paper_figures
from gsp_drake.paper.names import CASES, PAPER_CONTROLLERS
from gsp_drake.resources import package_version
from gsp_drake.scoring import tuning
from gsp_drake.simulation import plots, replay
from gsp_drake.simulation.closed_loop import build_closed_loop, simulate
from gsp_drake.simulation.scenarios import load_scenario, scenario_names
from gsp_drake.sweeps import sweep

DESCRIPTION = ("gsp-drake: a Gough-Stewart platform in Drake. Simulate a scenario with a "
               "controller, reproduce the paper's cases, sweep parameters on Dask, score and "
               "tune controllers, study forward kinematics and the workspace, calibrate a "
               "platform's kinematics, run the station and the controller as two programs over "
               "LCM. Run 'gsp-drake COMMAND --help' for a command's options.")


class RunDivergedError(Exception):
    """A simulated run that diverged: a result, reported in one line with exit status 1."""


class RunFailedError(Exception):
    """A failure while running (a full disk, an unreachable scheduler): one line, exit 1."""


class RefusedError(Exception):
    """A user's input refused before any work: one line, exit status 2."""


class Terminated(KeyboardInterrupt):
    """SIGTERM, handled as Ctrl-C is (each command says what completed; files stay whole)."""

    signal_name = "terminated (SIGTERM)"


def _on_sigterm(signum, frame):
    raise Terminated()


@contextlib.contextmanager
def refusals():
    """Checks of the user's input: a ValueError inside is a refusal. Outside these blocks a
    ValueError is a bug and gets its traceback."""
    try:
        yield
    except ValueError as error:
        raise RefusedError(str(error)) from None


@contextlib.contextmanager
def cluster_run():
    """Runs on the sweep engine: refusals (a folder of another study, in use) in one line,
    exit 2; an unreachable scheduler or a full disk in one line, exit 1; Ctrl-C / SIGTERM say
    what completed, exit 130 / 143."""
    try:
        with refusals():
            yield
    except sweep.SchedulerError as error:
        raise RunFailedError(str(error)) from None
    except sweep.SweepInterrupted as stop:
        print(f"gsp-drake: {stop}", file=sys.stderr)
        raise SystemExit(143 if stop.signal_name == Terminated.signal_name else 130) from None
    except files.DiskFullError as error:
        raise RunFailedError(f"cannot write {error.filename}: {error.strerror}; nothing partial "
                             f"is kept (results.csv holds whole rows only): free space and "
                             "rerun the same command to resume") from None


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
        scenario = load_scenario(args.scenario, overlay=args.scenario_text)
        if args.geometry:
            scenario = scenario.with_overrides(geometry=str(Path(args.geometry).resolve()))
            scenario.load_geometry()  # refused by name now, not when the Diagram is built
        controller, name = hardware_commands.controller_of(args, scenario)
        out = files.writable_folder(args.out)
        if args.over_lcm and (args.meshcat or args.realtime):
            raise ValueError("--over-lcm steps the station and the controller in lockstep: "
                             "--meshcat and --realtime do not apply (gsp-drake hardware-sim "
                             "and control run at real time)")
        url, key, warnings = "memq://", None, []
        if args.over_lcm:
            url = args.lcm_url or "memq://"
            warnings = [hardware_commands.check_lcm_url(url)]
            key, warning = hardware_commands.link_key(url, args.key, args.insecure)
            warnings.append(warning)
            hardware_commands.preflight.check_lcm_opens(url)
        elif args.lcm_url or args.key or args.insecure:
            raise ValueError("--lcm-url, --key and --insecure go with --over-lcm")
        if args.meshcat:
            meshcat = Meshcat()
            rate = 1.0 if rate is None else rate
        # Building refuses what only the Diagram can check (a trajectory past the stroke).
        loop = None if args.over_lcm else build_closed_loop(scenario, controller,
                                                             meshcat=meshcat)
    if meshcat is not None:
        print(f"Meshcat: open {meshcat.web_url()} to watch the run (paced at {rate:g}x real "
              "time)", flush=True)
    over_lcm = f" over LCM ({url}, station and controller in lockstep)" if loop is None else ""
    for warning in warnings:
        if warning:
            print(f"gsp-drake: {warning}", file=sys.stderr, flush=True)
    print(f"simulating {scenario.name} with {name} ({scenario.duration} s){over_lcm} ...")
    if loop is None:
        with refusals():
            over = simulate_over_lcm(scenario, controller, controller_name=name, key=key,
                                     lcm_url=url)
        run = over.run
        files.write_json(out / "timing.json", over.controller_timing.to_dict())
    else:
        run = simulate(loop, realtime_rate=rate)
    metrics, signals = run_metrics(run)
    if loop is None:
        metrics["link"] = {"station": over.station_timing.to_dict(),
                           "controller": over.controller_timing.to_dict()}
    stem = f"{scenario.name}_{_file_stem(name)}"
    # The metrics JSON is written last: a metrics file always has its signals beside it.
    files.save_npz(out / f"{stem}.npz", **signals)
    if metrics["status"] != "ok":
        files.write_json(out / f"{stem}.json", metrics)
        where = "station: " if loop is None else ""  # over LCM: the station's own line
        raise RunDivergedError(f"{where}the run diverged at t = "
                               f"{metrics['diverged_at_s']:.4f} s "
                               f"({metrics['signal']}): {metrics['message']}; wrote "
                               f"{out / (stem + '.json')} (status, no metrics) and the "
                               "signals up to then")
    plots.plot_run(signals, out / f"{stem}.png", f"{scenario.name}: {name}")
    written = [out / f"{stem}.npz", out / f"{stem}.png"]
    if args.html:
        replay.write_replay(run, out / "replay.html")
        written.append(out / "replay.html")
    files.write_json(out / f"{stem}.json", metrics)
    print(json.dumps(metrics, indent=1))
    print(f"wrote {out / (stem + '.json')}, {', '.join(str(w) for w in written)}"
          f"{' (the replay opens offline in a browser)' if args.html else ''}")


def _hardware_sim(args):
    with refusals():
        ready = hardware_commands.prepare(args)
    with hardware_commands.warned(ready.warnings), _link_failures():
        hardware_commands.run_hardware_sim(ready.scenario, out=Path(args.out),
                                           wait=args.wait_for_controller,
                                           settings=ready.settings, key=ready.key)


def _control(args):
    with refusals():
        ready = hardware_commands.prepare(args)
        controller, name = hardware_commands.controller_of(args, ready.scenario)
    with hardware_commands.warned(ready.warnings), _link_failures():
        hardware_commands.run_control(ready.scenario, controller, name, out=Path(args.out),
                                      wait=args.wait, settings=ready.settings, key=ready.key)


def _lcm_key(args):
    with refusals():
        path = write_key(args.file)
    print(f"wrote a new key to {path} (mode 0600): give it to both programs, --key {path}")


@contextlib.contextmanager
def _link_failures():
    """A broken link (no controller, the station gone) in one line, exit 1."""
    try:
        yield
    except hardware_commands.LinkError as error:
        raise RunFailedError(str(error)) from None


def _file_stem(reference):
    """A controller reference as a file name part (``mypkg.control:MyController`` ->
    ``mypkg.control-MyController``)."""
    return "".join(c if c.isalnum() or c in "._-" else "-" for c in reference)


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
        paper_figures.write_figures(signals, out)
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
    except KeyboardInterrupt as stop:
        total = len(CASES) * len(PAPER_CONTROLLERS)
        stopped = getattr(stop, "signal_name", "interrupted")
        print(f"gsp-drake: {stopped} after {len(done)} of {total} runs"
              f"{' (' + ', '.join(done) + ')' if done else ''}; written to {out}: "
              f"{', '.join(written) or 'nothing'} (each file whole)", file=sys.stderr)
        raise SystemExit(143 if isinstance(stop, Terminated) else 130) from None
    except files.DiskFullError as error:
        raise RunFailedError(f"cannot write {error.filename}: {error.strerror}; it was not "
                             f"written, and of {out} only these are whole: "
                             f"{', '.join(written) or 'nothing'}") from None
    print(fk_report.format_table(fk))
    print(f"[{time.perf_counter() - start:6.1f} s] wrote {out}/metrics.json, tables.md, "
          "tables.csv, fig05..fig14 PNGs, fk_study.*")


def _reproduce_runs(metrics, signals, done, start, runs):
    """The 15 runs; ``runs`` keeps each case's run of the proposed controller (replays)."""
    bar = tqdm(total=len(CASES) * len(PAPER_CONTROLLERS), desc="reproduce", unit="run",
               file=sys.stderr, disable=None)
    with bar:
        for case in CASES:
            metrics[case], signals[case] = {}, {}
            for name in PAPER_CONTROLLERS:
                bar.set_postfix_str(f"{case} / {name}")
                _reproduce_one(case, name, metrics, signals, done, start, runs)
                bar.update()


def _reproduce_one(case, name, metrics, signals, done, start, runs):
    run = cases.run_scenario(case, name)
    if name == "finite_time_smc":
        runs[case] = run
    m, s = run_metrics(run)
    if m["status"] != "ok":
        raise RunDivergedError(f"{case} with {name} diverged: {m['message']}")
    metrics[case][name], signals[case][name] = m, s
    done.append(f"{case}/{name}")
    tqdm.write(f"[{time.perf_counter() - start:6.1f} s] {case:<19} {name:<20} avg error "
               f"{np.mean(m['average_tracking_error_m']):.2e} m, effort "
               f"{np.mean(m['control_effort_N2s']):8.1f} N²s, wall {m['sim_wall_time_s']:.2f} s")


def _sweep(args):
    with refusals():
        spec = sweep.load_sweep(args.spec, max_runs=args.max_runs)  # read and checked once
        if args.scheduler is not None:
            sweep.check_address(args.scheduler)
        files.writable_folder(args.out)
    with cluster_run():  # the folder's lock and study are checked before any run
        result = sweep.sweep_study(spec, args.out, workers=args.workers,
                                   scheduler=args.scheduler, new=args.new,
                                   scheduler_timeout=args.scheduler_timeout)
    counts = result.counts
    print(f"wrote {result.results} ({sum(counts.values())} of {result.total} runs: "
          f"{counts['ok']} ok, {counts['diverged']} diverged, {counts['failed']} failed; "
          f"{result.ran} run now) and the plots beside it")


def _score(args):
    from gsp_drake.scoring import battery, scorecard

    with refusals():
        controllers = list(dict.fromkeys(args.controller))
        if len(controllers) != len(args.controller):
            raise ValueError("--controller: a controller is named twice")
        parameters = {}
        for path in args.parameters or []:
            target, values = read_parameters_file(
                path, controllers[0] if len(controllers) == 1 else None)
            if target not in controllers:
                raise ValueError(f"parameters file {path}: is for {target!r}, which is not "
                                 "scored (--controller)")
            parameters[target] = values
        for controller in controllers:  # every battery sweep checked before any run
            battery.battery_sweeps(controller, parameters=parameters.get(controller),
                                   scenario_overlay=args.scenario_text)
        if args.scheduler is not None:
            sweep.check_address(args.scheduler)
        out = files.writable_folder(args.out)
    start = time.perf_counter()
    with cluster_run():
        cards = battery.run_battery(controllers, out, parameters=parameters,
                                    workers=args.workers, scheduler=args.scheduler,
                                    scheduler_timeout=args.scheduler_timeout,
                                    scenario_overlay=args.scenario_text)
    command = "gsp-drake score " + " ".join(f"--controller {c}" for c in controllers) + (
        f" --scenario-text '{args.scenario_text}'" if args.scenario_text else "")
    # The shipped reference rows are of the standard battery: not beside an overlaid one.
    written = scorecard.write_scorecard(cards, out, command=command,
                                        reference=[] if args.scenario_text else None)
    if args.html:
        for card in cards:
            loop = build_closed_loop(load_scenario("disturbance_step",
                                                   overlay=args.scenario_text), make_controller(
                card.controller, **parameters.get(card.controller, {})))
            path = out / f"replay_{battery.folder_name(card.controller)}_case3.html"
            replay.write_replay(simulate(loop), path)
            written.append(path)
    print((out / "scorecard.md").read_text())
    print(f"[{time.perf_counter() - start:.1f} s] wrote {', '.join(str(w) for w in written)}")


def _tune(args):
    tuning.tune_command(args, refusals=refusals, run_failed=RunFailedError,
                        terminated=Terminated)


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
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {text}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {text}")
    return value


def _cluster_arguments(parser):
    parser.add_argument("--workers", type=_positive_int, default=None,
                        help="local worker processes (default: one per core)")
    parser.add_argument("--scheduler", default=None, metavar="ADDRESS",
                        help="an existing Dask scheduler (tcp://HOST:PORT) instead of a local "
                             "cluster")
    parser.add_argument("--scheduler-timeout", type=_positive_float,
                        default=sweep.DEFAULT_SCHEDULER_TIMEOUT_S, metavar="SECONDS",
                        help="how long to try to reach --scheduler (default 10 s)")


def _controller_choices():
    """The controller names for --help (a broken plugin is refused when it is used, not
    here)."""
    try:
        return " | ".join(controller_names())
    except ValueError:
        return " | ".join(CONTROLLERS)


class _Parser(argparse.ArgumentParser):
    """argparse with its refusals in one line (no usage block): ``gsp-drake: error: ...``."""

    def error(self, message):
        self.exit(2, f"gsp-drake: error: {self.prog.split()[-1]}: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    """The ``gsp-drake`` command line: a sub-command each, its ``run`` set to its handler.

    Returns:
        The parser (``tests/test_docs.py`` parses every command the docs show with it).
    """
    parser = _Parser(prog="gsp-drake", description=DESCRIPTION)
    parser.add_argument("--version", action="version",
                        version=f"gsp-drake {package_version()}")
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
    sim.add_argument("--scenario-text", metavar="YAML",
                     help="a YAML mapping written over the scenario, e.g. "
                          "'{faults: {sensor_noise_std: 1e-4}}'")
    sim.add_argument("--geometry", metavar="FILE",
                     help="the platform's geometry YAML (default: the scenario's, Table 1)")
    sim.add_argument("--controller", default=None, metavar="CONTROLLER",
                     help=f"{_controller_choices()} | package.module:Class (a "
                          "LegController subclass); default: the scenario's")
    sim.add_argument("--parameters", metavar="FILE",
                     help="the controller's parameters (a YAML, as gsp-drake tune writes)")
    sim.add_argument("--out", default="results")
    sim.add_argument("--html", action="store_true",
                     help="also write OUT/replay.html, a self-contained Meshcat replay")
    sim.add_argument("--meshcat", action="store_true",
                     help="serve Meshcat during the run (prints the URL; paced at real time)")
    sim.add_argument("--realtime", type=_positive_float, default=None, metavar="RATE",
                     help="pace the run at RATE x real time")
    sim.add_argument("--over-lcm", action="store_true",
                     help="the station and the controller talk over LCM (memq://, in this "
                          "process): the path of hardware-sim and control; writes timing.json")
    sim.add_argument("--lcm-url", default=None, metavar="URL",
                     help="with --over-lcm: the bus (default memq://, in this process; a "
                          "udpm:// URL sends every message through the host's sockets)")
    hardware_commands.add_key_arguments(sim)
    sim.set_defaults(run=_simulate)
    station, control = hardware_commands.add_hardware_parsers(
        sub, positive_float=_positive_float)
    station.set_defaults(run=_hardware_sim)
    control.set_defaults(run=_control)
    key = sub.add_parser("lcm-key", help="write a new key for the LCM link (32 random bytes "
                         "as 64 hex characters, mode 0600)")
    key.add_argument("file", metavar="FILE", help="the key file to create (not overwritten)")
    key.set_defaults(run=_lcm_key)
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
    _cluster_arguments(swp)
    swp.add_argument("--max-runs", type=_positive_int, default=sweep.DEFAULT_MAX_RUNS,
                     metavar="N", help="refuse a spec of more runs than N (default 100000)")
    swp.add_argument("--new", action="store_true",
                     help="start OUT over for this spec, moving another study's files to "
                          "OUT/previous-DATE/")
    swp.set_defaults(run=_sweep)
    sco = sub.add_parser("score", help="score controllers on the paper's battery (Dask)")
    sco.add_argument("--controller", action="append", required=True, metavar="CONTROLLER",
                     help="a shipped name or package.module:Class; repeat for several")
    sco.add_argument("--parameters", action="append", metavar="FILE",
                     help="a parameters YAML (as gsp-drake tune writes); repeatable")
    sco.add_argument("--scenario-text", metavar="YAML",
                     help="a YAML mapping written over every battery scenario, e.g. "
                          "'{drives: {kind: electric}}'")
    sco.add_argument("--out", required=True)
    _cluster_arguments(sco)
    sco.add_argument("--html", action="store_true",
                     help="also write a Meshcat replay of each scored controller in Case 3")
    sco.set_defaults(run=_score)
    tuning.add_tune_parser(sub, positive_int=_positive_int, positive_float=_positive_float,
                           cluster_arguments=_cluster_arguments).set_defaults(run=_tune)
    wsp = sub.add_parser("workspace", help="a platform's workspace, dexterity, singularities, "
                         "force and stiffness margins")
    wsp.add_argument("--geometry", help="geometry YAML (default: Table 1)")
    wsp.add_argument("--out", required=True)
    wsp.add_argument("--leg-stiffness", type=_positive_float,
                     default=workspace_report.LEG_STIFFNESS_N_PER_M, metavar="N_PER_M")
    wsp.set_defaults(run=_workspace)
    cue_report.add_cue_parser(sub, refusals=refusals, run_diverged=RunDivergedError)
    calibration_report.add_calibrate_parser(sub, _positive_float, _positive_int,
                                            refusals=refusals)
    gen = sub.add_parser("generate-model", help="write the SDF model generated from a geometry")
    gen.add_argument("--geometry", help="geometry YAML (default: models/gsp_table1.yaml)")
    gen.add_argument("--out", help="SDF path (default: models/gough_stewart.sdf)")
    gen.set_defaults(run=_generate_model)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Runs ``gsp-drake ARGV`` (default: the process's arguments).

    Args:
        argv: The arguments after ``gsp-drake``.

    Returns:
        The exit status: 0 done; 1 a run that failed or diverged, or a controller that
        failed while running (one line says why: ``ControllerFailure``); 2 a refused input,
        or a controller whose ``__init__`` raised (one line names it); 130 / 143 interrupted
        by Ctrl-C / SIGTERM.
    """
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as stop:  # argparse's refusal (status 2) or --help (0)
        return stop.code
    previous = None
    with contextlib.suppress(ValueError):  # only the main thread may set a handler
        previous = signal.signal(signal.SIGTERM, _on_sigterm)
    try:
        args.run(args)
    except RefusedError as error:  # a user's mistake, refused before running
        print(f"gsp-drake: error: {shorten(str(error), 1000)}", file=sys.stderr)
        return 2
    except (RunDivergedError, RunFailedError) as failed:
        print(f"gsp-drake: {shorten(str(failed), 1000)}", file=sys.stderr)
        return 1
    except ControllerFailure as failed:  # a user's controller raised or gave no six forces
        print(f"gsp-drake: {shorten(str(failed), 1000)}", file=sys.stderr)
        return 1
    except files.DiskFullError as error:
        print(f"gsp-drake: cannot write {error.filename}: {error.strerror}; it was not written "
              "(no partial file is left)", file=sys.stderr)
        return 1
    except KeyboardInterrupt as stop:
        print(f"gsp-drake: {getattr(stop, 'signal_name', 'interrupted')}", file=sys.stderr)
        return 143 if isinstance(stop, Terminated) else 130
    except SystemExit as stop:
        return stop.code
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
    return 0


if __name__ == "__main__":
    sys.exit(main())
