"""The command line of the two programs: ``gsp-drake hardware-sim`` and ``gsp-drake control``
(parsers, and what each writes)."""

import argparse
import contextlib
import json
import sys
import time
from pathlib import Path

import numpy as np
from pydrake.lcm import DrakeLcm

from gsp_drake import files
from gsp_drake.control.registry import make_controller, read_parameters_file
from gsp_drake.hardware.bus import Bus
from gsp_drake.hardware.controller_program import ControllerNode, LinkLostError
from gsp_drake.hardware.realtime import RealtimeSettings, realtime_settings
from gsp_drake.hardware.station_program import StationRun, build_hardware_station
from gsp_drake.hardware.timing import Timing
from gsp_drake.lcmtypes import lcmt_gsp_status
from gsp_drake.simulation.lcm_link import LINK_STATUS, check_lcm_url
from gsp_drake.simulation.scenarios import ScenarioConfig, load_scenario, scenario_names
from gsp_drake.study import cases, plots

DEFAULT_WAIT_S = 30.0


class LinkError(Exception):
    """A run that failed (no controller, the station gone, the platform driven past its
    limits): one line, exit status 1."""


def add_common_arguments(parser: argparse.ArgumentParser, positive_float):
    """The options both programs take (the scenario, the bus, real-time settings)."""
    parser.add_argument("--scenario", required=True,
                        help=f"{' | '.join(scenario_names())} | a scenario YAML file")
    parser.add_argument("--scenario-text", metavar="YAML",
                        help="a YAML mapping written over the scenario, e.g. "
                             "'{hardware: {command_expire: 0.01}}'")
    parser.add_argument("--out", required=True, metavar="DIR")
    parser.add_argument("--lcm-url", default=None, metavar="URL",
                        help="the LCM bus (default: the scenario's lcm_url, "
                             "udpm://239.255.76.67:7667?ttl=0)")
    parser.add_argument("--allow-network", action="store_true",
                        help="allow a URL with ttl > 0 (traffic leaves this host, "
                             "unauthenticated)")
    parser.add_argument("--duration", type=positive_float, default=None, metavar="T",
                        help="seconds of station time (default: the scenario's); give both "
                             "programs the same")
    parser.add_argument("--cpu", type=int, default=None, metavar="N",
                        help="pin the loop's thread to CPU N (os.sched_setaffinity)")
    parser.add_argument("--helper-cpu", type=int, default=None, metavar="N",
                        help="pin the process's other threads (LCM's socket readers) to CPU "
                             "N, off the loop's CPU (the controller's, where they preempt "
                             "it)")
    parser.add_argument("--rt-priority", type=int, default=None, metavar="P",
                        help="run under SCHED_FIFO at priority P (1-99), where permitted")
    parser.add_argument("--gc", choices=("freeze", "on"), default="freeze",
                        help="freeze: no garbage collection inside the loop (default)")
    parser.add_argument("--busy-wait", action="store_true",
                        help="spin between cycles instead of sleeping (no wake-up latency; "
                             "takes a whole CPU: pin it with --cpu)")


def _non_negative(text):
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not value >= 0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"must be a number >= 0, got {text!r}")
    return value


def add_hardware_parsers(subparsers, *, positive_float):
    """Adds ``hardware-sim`` and ``control`` to the CLI's sub-commands (their ``run`` is set
    by the CLI)."""
    station = subparsers.add_parser(
        "hardware-sim", help="the station alone (plant, drives, sensors, faults) behind LCM, "
                             "paced at real time: what a real platform's driver is")
    add_common_arguments(station, positive_float)
    station.add_argument("--wait-for-controller", type=_non_negative, default=DEFAULT_WAIT_S,
                         metavar="S", help="wait up to S s for a controller to answer status 0 "
                         "before the run starts (0: start at once, holding until commands "
                         "come; default 30)")
    control = subparsers.add_parser(
        "control", help="the controller stack alone, stepped by each status over LCM")
    add_common_arguments(control, positive_float)
    control.add_argument("--controller", default=None, metavar="CONTROLLER",
                         help="a shipped name or package.module:Class (default: the "
                              "scenario's)")
    control.add_argument("--parameters", metavar="FILE",
                         help="the controller's parameters (a YAML, as gsp-drake tune writes)")
    control.add_argument("--wait", type=positive_float, default=DEFAULT_WAIT_S, metavar="S",
                         help="wait up to S s for the station's first status (default 30)")
    return station, control


def scenario_of(args) -> ScenarioConfig:
    """The scenario with --scenario-text, --duration and --lcm-url applied (ValueError)."""
    scenario = load_scenario(args.scenario, overlay=args.scenario_text)
    changes = {}
    if args.duration is not None:
        changes["duration"] = args.duration
    if args.lcm_url is not None:
        changes["lcm_url"] = args.lcm_url
    return scenario.with_overrides(**changes) if changes else scenario


def prepare(args) -> tuple[ScenarioConfig, str, RealtimeSettings]:
    """What both programs check before anything runs: the scenario, the bus (ValueError for a
    URL that leaves the host without --allow-network; the warning line otherwise), the
    real-time settings and the output folder."""
    scenario = scenario_of(args)
    warning = check_lcm_url(scenario.lcm_url, allow_network=args.allow_network)
    if scenario.lcm_url.startswith("memq"):
        raise ValueError(f"lcm_url = {scenario.lcm_url!r}: memq:// is a bus inside one "
                         "process; the two programs need udpm:// (or run both in one "
                         "process: gsp-drake simulate --over-lcm)")
    settings = RealtimeSettings(cpu=args.cpu, helper_cpu=args.helper_cpu,
                                priority=args.rt_priority, gc=args.gc, busy_wait=args.busy_wait)
    files.writable_folder(args.out)
    return scenario, warning, settings


def controller_of(args, scenario):
    """(the controller, its name) from --controller / --parameters or the scenario's (for
    gsp-drake simulate and control: one reading of those options)."""
    name = args.controller or (scenario.controller.name if scenario.controller else None)
    if not name:
        raise ValueError(f"scenario {scenario.name} names no controller: give --controller "
                         "or add 'controller: {name: ...}' to it")
    parameters = dict(scenario.controller.parameters) if scenario.controller and \
        scenario.controller.name == name else {}
    if args.parameters:
        parameters.update(read_parameters_file(args.parameters, name)[1])
    return make_controller(name, **parameters), name


def _say(text):
    print(f"gsp-drake: {text}", flush=True)


def run_hardware_sim(scenario: ScenarioConfig, *, out: Path, wait: float,
                     settings: RealtimeSettings) -> dict:
    """The station program: waits for a controller, runs paced at real time, writes
    ``station.json`` (``simulate``'s metrics), ``station.npz``, ``station.png`` and
    ``timing.json`` in ``out``; returns the metrics. Ctrl-C / SIGTERM end the run early, the
    files written all the same (then re-raised)."""
    out = Path(out)
    lcm = DrakeLcm(scenario.lcm_url)
    hardware = build_hardware_station(scenario, lcm=lcm, realtime=True)
    run = StationRun(hardware, count_bus=Bus(scenario.lcm_url))
    on_step = _watch(run)
    _say(f"station: {scenario.name} on {scenario.lcm_url}: publishing status 0, waiting up to "
         f"{wait:g} s for a controller (gsp-drake control --scenario ... on the same bus)")
    interrupted = None
    with realtime_settings(settings) as applied:
        answered = run.start(wait=wait) if wait > 0 else run.start()
        if not answered and wait > 0:
            raise LinkError(f"no controller answered status 0 within {wait:g} s on "
                            f"{scenario.lcm_url}: is gsp-drake control running on that bus?")
        _say(f"station: running {scenario.duration:g} s at real time "
             f"(settings {json.dumps(applied)})")
        try:
            run.run_realtime(scenario.duration, busy_wait=settings.busy_wait, on_step=on_step)
        except KeyboardInterrupt as stop:
            interrupted = stop
    result, timing = run.finish()
    timing.notes.update(_switch_notes(applied))
    metrics = write_station_outputs(result, timing, out, "station")
    _say(f"station: {metrics['status']} at t = {result.signals['time'][-1]:.3f} s "
         f"({timing.notes['stop_reason']}); {timing.cycles} cycles with a command, "
         f"{timing.on_time_share:.2%} answered in time, {timing.missed} held for want of a "
         f"fresh one; wrote {out / 'station.json'}, station.npz, station.png, timing.json")
    if interrupted is not None:
        raise interrupted
    if metrics["status"] != "ok":
        raise LinkError(f"station: the run diverged at t = {metrics['diverged_at_s']:.4f} s "
                        f"({metrics['signal']}): {metrics['message']}; the drives were "
                        f"commanded past the platform's limits (wrote {out / 'station.json'})")
    return metrics


def _watch(run: StationRun):
    """An ``on_step`` that says when the station starts and stops holding, and ends the run
    on a ``stop`` command (one cached Eval a step)."""
    gate = run.hardware.gate
    gate_context = gate.GetMyContextFromRoot(run.context)
    columns = {name: k for k, name in enumerate(LINK_STATUS)}
    announced = {"hold": False}
    no_command = lcmt_gsp_status.FAULT_NO_COMMAND

    def on_step(run):
        link = gate.link_status_output.Eval(gate_context)
        if link[columns["stop"]]:
            run.stop_reason = "a stop command"
            return False
        holding = bool(link[columns["holding"]])
        bits = int(link[columns["fault_bits"]])
        if holding and not announced["hold"] and not bits & no_command:
            announced["hold"] = True
            why = "no fresh command (older than command_expire)" if bits & \
                lcmt_gsp_status.FAULT_COMMAND_EXPIRED else "a hold command"
            _say(f"station: t = {run.time:.3f} s: {why}: the drives hold the platform")
        elif not holding and announced["hold"]:
            announced["hold"] = False
            _say(f"station: t = {run.time:.3f} s: fresh commands again: running")
        return True

    return on_step


def write_station_outputs(result, timing: Timing, out: Path, stem: str) -> dict:
    """``stem``.npz, ``stem``.png, ``timing.json`` and, last, ``stem``.json (``simulate``'s
    metrics plus ``link``: the station's counts and timing)."""
    metrics, signals = cases.run_metrics(result)
    metrics["link"] = timing.to_dict()
    files.save_npz(out / f"{stem}.npz", **signals)
    if metrics["status"] == "ok" and len(signals["time"]) > 2:
        plots.plot_run(signals, out / f"{stem}.png",
                       f"{result.loop.scenario.name}: station over LCM")
    files.write_json(out / "timing.json", timing.to_dict())
    files.write_json(out / f"{stem}.json", metrics)
    return metrics


def run_control(scenario: ScenarioConfig, controller, name: str, *, out: Path, wait: float,
                settings: RealtimeSettings) -> dict:
    """The controller program: answers statuses until the station stops (exit 0) or the link
    breaks (``LinkError``, after sending ``hold``); writes ``control.json`` (tracking as the
    controller saw it, its counts), ``control.npz`` and ``timing.json`` in ``out``."""
    out = Path(out)
    node = ControllerNode(scenario, controller, lcm=Bus(scenario.lcm_url), controller_name=name)
    link = scenario.hardware
    _say(f"control: {name} on {scenario.lcm_url}, waiting up to {wait:g} s for the station")
    failure = interrupted = None
    started, announced = time.monotonic(), False
    with realtime_settings(settings) as applied:
        try:
            timeout_ms = 0 if settings.busy_wait else 10
            while not node.station_stopping:
                node.poll(timeout_ms)
                now = time.perf_counter()
                if node.last_received is None:
                    if time.monotonic() - started > wait:
                        raise LinkLostError(f"no status from the station within {wait:g} s on "
                                            f"{scenario.lcm_url}")
                    continue
                if not announced:
                    announced = True
                    _say(f"control: statuses from the station; answering each (settings "
                         f"{json.dumps(applied)})")
                if now - node.last_received > link.status_timeout:
                    node.send_hold()
                    raise LinkLostError(f"no status for {link.status_timeout:g} s "
                                        "(status_timeout): sent hold")
        except LinkLostError as error:
            failure = error
        except KeyboardInterrupt as stop:
            node.send_hold()
            interrupted = stop
    timing = node.timing()
    timing.notes.update(_switch_notes(applied))
    metrics = node.metrics()
    if failure is not None:
        metrics["status"] = "link lost"
        metrics["message"] = str(failure)
    rows = node.rows()
    files.save_npz(out / "control.npz", **{k: np.asarray(v) for k, v in vars(rows).items()})
    files.write_json(out / "timing.json", timing.to_dict())
    files.write_json(out / "control.json", {**metrics, "timing": timing.to_dict()})
    _say(f"control: {len(rows.time)} statuses answered, latency p50 "
         f"{_us(timing.latency_p50_s)} p99 {_us(timing.latency_p99_s)} max "
         f"{_us(timing.latency_max_s)}, {timing.on_time_share:.2%} within the period; wrote "
         f"{out / 'control.json'}, control.npz, timing.json")
    if interrupted is not None:
        raise interrupted
    if failure is not None:
        raise LinkError(f"control: {failure}")
    return metrics


def _switch_notes(applied: dict) -> dict:
    """timing.json's ``loop_voluntary_switches`` and ``loop_involuntary_switches``: how often
    the loop's thread waited, and was preempted, during the run (where the OS says)."""
    return {f"loop_{kind}_switches": applied[f"{kind}_switches"]
            for kind in ("voluntary", "involuntary") if f"{kind}_switches" in applied}


def _us(seconds):
    return "-" if seconds is None else f"{seconds * 1e6:.0f} us"


@contextlib.contextmanager
def warned(warning: str):
    """Prints the bus warning (ttl > 0) before the run, to stderr."""
    if warning:
        print(f"gsp-drake: {warning}", file=sys.stderr, flush=True)
    yield
