"""The command line of the two programs: ``gsp-drake hardware-sim`` and ``gsp-drake control``
(parsers, and what each writes)."""

import argparse
import contextlib
import dataclasses
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

from gsp_drake import files
from gsp_drake.control.registry import make_controller, read_parameters_file
from gsp_drake.hardware import preflight
from gsp_drake.hardware.auth import read_key
from gsp_drake.hardware.bus import Bus
from gsp_drake.hardware.controller_program import (
    ControllerNode,
    ControllerStoppedError,
    LinkLostError,
)
from gsp_drake.hardware.gate import LINK_STATUS
from gsp_drake.hardware.messages import check_lcm_url
from gsp_drake.hardware.realtime import WAIT_MODES, RealtimeSettings, realtime_settings
from gsp_drake.hardware.station_program import StationRun, build_hardware_station
from gsp_drake.hardware.timing import Timing
from gsp_drake.lcmtypes import lcmt_gsp_status
from gsp_drake.metrics import run_metrics
from gsp_drake.simulation import plots
from gsp_drake.simulation.scenarios import ScenarioConfig, load_scenario, scenario_names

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
                        help="allow a URL with ttl > 0 (traffic leaves this host)")
    add_key_arguments(parser)
    parser.add_argument("--duration", type=positive_float, default=None, metavar="T",
                        help="seconds of station time (default: the scenario's); give both "
                             "programs the same")
    parser.add_argument("--cpu", type=int, default=None, metavar="N",
                        help="pin the loop's thread to CPU N (os.sched_setaffinity)")
    parser.add_argument("--helper-cpu", type=int, default=None, metavar="N",
                        help="pin the process's other threads (LCM's socket readers) to CPU "
                             "N, off the loop's CPU (the controller's, where they preempt "
                             "it)")
    parser.add_argument("--helper-policy", choices=("batch", "normal"), default="batch",
                        help="with --helper-cpu: the other threads under SCHED_BATCH (they "
                             "never preempt the loop when a packet wakes them; default) or "
                             "the normal policy")
    parser.add_argument("--rt-priority", type=int, default=None, metavar="P",
                        help="run under SCHED_FIFO at priority P (1-99), where permitted")
    parser.add_argument("--gc", choices=("freeze", "on"), default="freeze",
                        help="freeze: no garbage collection inside the loop (default)")
    parser.add_argument("--wait-mode", choices=WAIT_MODES, default=None,
                        help="how the loop waits between cycles: sleep (the CPU idles, and "
                             "the next cycle runs slower), yield (spins yielding to any other "
                             "thread), spin (a whole CPU); default: yield for hardware-sim, "
                             "sleep for control")
    parser.add_argument("--busy-wait", action="store_true",
                        help="the same as --wait-mode spin (no wake-up latency; takes a whole "
                             "CPU: pin it with --cpu)")


def add_key_arguments(parser: argparse.ArgumentParser):
    """--key and --insecure: the bus's shared key (or none, said so)."""
    parser.add_argument("--key", metavar="FILE", default=None,
                        help="the link's key file (gsp-drake lcm-key FILE writes one): every "
                             "message is signed and checked with it; needed over udpm://")
    parser.add_argument("--insecure", action="store_true",
                        help="run over udpm:// without a key (any process on the host can "
                             "then command the platform; a warning says so)")


def link_key(url: str, key_file: str | None, insecure: bool) -> tuple[bytes | None, str]:
    """The key for ``url`` and a warning line ("" for none): over udpm:// a key is needed
    unless ``insecure``; memq:// (one process) needs none but may have one. ValueError (one
    line) for a key file that cannot be used, or a udpm:// bus with neither."""
    if key_file is not None:
        if insecure:
            raise ValueError("--key and --insecure: give one of them")
        return read_key(key_file), ""
    if url.startswith("memq"):
        return None, ""
    if not insecure:
        raise ValueError(f"lcm_url = {url!r}: the bus is open to every process on this host: "
                         "give --key FILE (gsp-drake lcm-key FILE writes one; give both "
                         "programs the same) or --insecure")
    return None, (f"warning: --insecure: the messages on {url} are not authenticated; any "
                  "process on this host can read them and command the platform")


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


@dataclasses.dataclass
class Prepared:
    """What a program checked before it runs: the scenario, the key (None: none), the warning
    lines to print at the start, the real-time settings."""

    scenario: ScenarioConfig
    key: bytes | None
    warnings: list[str]
    settings: RealtimeSettings


def prepare(args) -> Prepared:
    """What both programs check before anything runs, each refusal one line (ValueError): the
    scenario; the bus (a URL that leaves the host without --allow-network, that LCM cannot
    open, or with no multicast route here); the key (--key, or --insecure over udpm://); the
    real-time settings (a CPU not available here); the output folder."""
    scenario = scenario_of(args)
    warnings = [check_lcm_url(scenario.lcm_url, allow_network=args.allow_network)]
    if scenario.lcm_url.startswith("memq"):
        raise ValueError(f"lcm_url = {scenario.lcm_url!r}: memq:// is a bus inside one "
                         "process; the two programs need udpm:// (or run both in one "
                         "process: gsp-drake simulate --over-lcm)")
    key, warning = link_key(scenario.lcm_url, args.key, args.insecure)
    warnings.append(warning)
    settings = RealtimeSettings(cpu=args.cpu, helper_cpu=args.helper_cpu,
                                priority=args.rt_priority, gc=args.gc,
                                wait="spin" if args.busy_wait else args.wait_mode,
                                helper_batch=args.helper_policy == "batch")
    preflight.check_cpus(cpu=args.cpu, helper_cpu=args.helper_cpu)
    preflight.check_lcm_opens(scenario.lcm_url)
    files.writable_folder(args.out)
    return Prepared(scenario, key, [w for w in warnings if w], settings)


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


def _signal_name(stop: KeyboardInterrupt) -> str:
    """"SIGTERM" for the CLI's ``Terminated``, else "SIGINT"."""
    return "SIGTERM" if "SIGTERM" in getattr(stop, "signal_name", "") else "SIGINT"


def run_hardware_sim(scenario: ScenarioConfig, *, out: Path, wait: float,
                     settings: RealtimeSettings, key: bytes | None = None) -> dict:
    """The station program: waits for a controller, runs paced at real time, writes
    ``station.json`` (``simulate``'s metrics, its ``status`` in words), ``station.npz``,
    ``station.png`` and ``timing.json`` in ``out``; returns the metrics. Ctrl-C / SIGTERM end
    the run early, the files written all the same ("interrupted at t = ..."; then
    re-raised); a run that diverged, or held for want of a valid command, ends in
    ``LinkError`` after its files are written."""
    out = Path(out)
    hardware = build_hardware_station(scenario, realtime=True, key=key)
    run = StationRun(hardware, bus=Bus(scenario.lcm_url))
    on_step = _watch(run)
    _say(f"station: {scenario.name} on {scenario.lcm_url} ("
         f"{'authenticated' if key is not None else 'NOT authenticated'}): publishing status "
         f"0, waiting up to {wait:g} s for a controller (gsp-drake control --scenario ... on "
         "the same bus)")
    interrupted = None
    applied = {}
    try:
        with realtime_settings(settings) as applied:
            answered = run.start(wait=wait) if wait > 0 else run.start()
            if not answered and wait > 0:
                raise LinkError(f"no controller answered status 0 within {wait:g} s on "
                                f"{scenario.lcm_url}: is gsp-drake control running on that "
                                "bus (with the same --key)?")
            _say(f"station: running {scenario.duration:g} s at real time "
                 f"(settings {json.dumps(applied)})")
            run.run_realtime(scenario.duration, wait=settings.wait or "yield",
                             on_step=on_step)
    except KeyboardInterrupt as stop:
        interrupted = stop
        run.interrupted = _signal_name(stop)
    result, timing = run.finish()
    timing.notes.update(_switch_notes(applied))
    metrics = write_station_outputs(result, timing, out, "station", status=run.outcome())
    others = timing.notes["other_controllers"]
    refused = timing.notes["refused_total"] + timing.notes["dropped_over_rate"]
    _say(f"station: {metrics['status']} at t = {result.signals['time'][-1]:.3f} s "
         f"({timing.notes['stop_reason']}); {timing.cycles} cycles with a command, "
         f"{timing.on_time_share:.2%} answered in time, {timing.missed} held for want of a "
         f"fresh one; {refused} messages refused"
         f"{'; refused other controllers ' + ', '.join(others) if others else ''}; wrote "
         f"{out / 'station.json'}, station.npz, station.png, timing.json")
    if interrupted is not None:
        raise interrupted
    if result.status != "ok":
        raise LinkError(f"station: the run diverged at t = {metrics['diverged_at_s']:.4f} s "
                        f"({metrics['signal']}): {metrics['message']} (wrote "
                        f"{out / 'station.json'})")
    if metrics["status"] != "ok":
        raise LinkError(f"station: {metrics['status']} (wrote {out / 'station.json'})")
    return metrics


def _watch(run: StationRun):
    """An ``on_step`` that says when the station starts and stops holding (and why), when
    another controller is refused, and when a protective stop trips."""
    decision = run.gate.decision
    holding_at, protective_at, bits_at = (LINK_STATUS.index(name) for name in (
        "holding", "protective_stop", "fault_bits"))
    state = {"hold": False, "other": 0, "protective": False}
    no_command = lcmt_gsp_status.FAULT_NO_COMMAND
    reader = run.reader

    def on_step(run):
        holding = bool(decision[holding_at])
        bits = int(decision[bits_at])
        if decision[protective_at] and not state["protective"]:
            state["protective"] = True
            _say(f"station: t = {run.time:.3f} s: PROTECTIVE STOP (a leg beyond "
                 "velocity_limit or within stroke_margin of an end): the drives hold until "
                 "the controller re-arms them (hold, then run)")
        elif not decision[protective_at] and state["protective"]:
            state["protective"] = False
            _say(f"station: t = {run.time:.3f} s: re-armed")
        if holding and not state["hold"] and not bits & no_command:
            state["hold"] = True
            why = "no fresh command (older than command_expire)" if bits & \
                lcmt_gsp_status.FAULT_COMMAND_EXPIRED else "a hold command" if bits & \
                lcmt_gsp_status.FAULT_HOLD_COMMANDED else "a protective stop"
            _say(f"station: t = {run.time:.3f} s: {why}: the drives hold the platform")
        elif not holding and state["hold"]:
            state["hold"] = False
            _say(f"station: t = {run.time:.3f} s: fresh commands again: running")
        others = reader.counts["refused_other_controller"]
        if others and not state["other"]:
            state["other"] = others
            _say(f"station: t = {run.time:.3f} s: refusing another controller's commands "
                 "(the session is owned)")
        return True

    return on_step


def write_station_outputs(result, timing: Timing, out: Path, stem: str, *,
                          status: str = "ok") -> dict:
    """``stem``.npz, ``stem``.png, ``timing.json`` and, last, ``stem``.json (``simulate``'s
    metrics plus ``link``: the station's counts and timing); ``status``: the station's
    outcome in words (``StationRun.outcome``), which a run that did not diverge reports."""
    metrics, signals = run_metrics(result)
    if metrics["status"] == "ok":
        metrics["status"] = status
    metrics["link"] = timing.to_dict()
    files.save_npz(out / f"{stem}.npz", **signals)
    if result.status == "ok" and len(signals["time"]) > 2:
        plots.plot_run(signals, out / f"{stem}.png",
                       f"{result.loop.scenario.name}: station over LCM")
    files.write_json(out / "timing.json", timing.to_dict())
    files.write_json(out / f"{stem}.json", metrics)
    return metrics


def run_control(scenario: ScenarioConfig, controller, name: str, *, out: Path, wait: float,
                settings: RealtimeSettings, key: bytes | None = None) -> dict:
    """The controller program: answers statuses until the station stops (exit 0) or the link
    breaks (``LinkError``, after sending ``hold``); writes ``control.json`` (tracking as the
    controller saw it, its counts), ``control.npz`` and ``timing.json`` in ``out``. Ctrl-C /
    SIGTERM: sends ``hold``, writes its files, re-raised (exit 130 / 143)."""
    out = Path(out)
    bus = Bus(scenario.lcm_url)
    node = ControllerNode(scenario, controller, lcm=bus, controller_name=name, key=key)
    link = scenario.hardware
    _say(f"control: {name} on {scenario.lcm_url} ("
         f"{'authenticated' if key is not None else 'NOT authenticated'}), waiting up to "
         f"{wait:g} s for the station")
    failure = interrupted = None
    started, announced = time.monotonic(), False
    applied = {}
    try:
        with realtime_settings(settings) as applied:
            mode = settings.wait or "sleep"
            timeout_ms = 10 if mode == "sleep" else 0
            while not node.station_stopping:
                if not node.poll(timeout_ms) and mode == "yield":
                    os.sched_yield()
                now = time.perf_counter()
                if node.last_received is None:
                    if time.monotonic() - started > wait:
                        raise LinkLostError(f"no status from the station within {wait:g} s "
                                            f"on {scenario.lcm_url} (with the same --key?)")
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
        metrics["status"] = "controller failed" if isinstance(
            failure, ControllerStoppedError) else "link lost"
        metrics["message"] = str(failure)
    elif interrupted is not None:
        metrics["status"] = (f"interrupted at status {node.last_sequence} "
                             f"({_signal_name(interrupted)}): sent hold")
    rows = node.rows()
    files.save_npz(out / "control.npz", **{k: np.asarray(v) for k, v in vars(rows).items()})
    files.write_json(out / "timing.json", timing.to_dict())
    files.write_json(out / "control.json", {**metrics, "timing": timing.to_dict()})
    refused = sum(node.counts[k] for k in ("refused", "refused_unauthenticated",
                                           "refused_session", "refused_ahead"))
    _say(f"control: {len(rows.time)} statuses answered, latency p50 "
         f"{_us(timing.latency_p50_s)} p99 {_us(timing.latency_p99_s)} max "
         f"{_us(timing.latency_max_s)}, {timing.on_time_share:.2%} within the period, "
         f"{refused} statuses refused; wrote {out / 'control.json'}, control.npz, "
         "timing.json")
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
def warned(warnings: list[str]):
    """Prints the bus's warnings (ttl > 0, --insecure) before the run, to stderr."""
    for warning in warnings:
        print(f"gsp-drake: {warning}", file=sys.stderr, flush=True)
    yield
