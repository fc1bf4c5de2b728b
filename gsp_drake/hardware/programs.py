"""The three ways a scenario runs, each one function a notebook can call as the command line
does: ``simulate_scenario`` (the closed loop in this process, or the station and the
controller over LCM in lockstep: ``gsp-drake simulate``), ``hardware_sim`` (the station alone
behind LCM, paced at real time: ``gsp-drake hardware-sim``) and ``control`` (the controller
stack alone, stepped by each status: ``gsp-drake control``), with what each writes.

Each checks everything first (``InputError``, one line, before any work), gives its progress
lines to ``say`` (``gsp-drake: station: ...`` on stdout by default), its warning lines to
``warn`` and ends in ``RunFailedError`` (``LinkError``) for a run that failed or diverged,
after writing its files. A parameter a line names is quoted in backticks (`` `key_file` ``),
and so is a function of the library it points to (`` `control` ``); the command line names
them by their flag and command. A message written into a file (control.json's ``message``)
says the parameter in words (``errors.in_words``).
"""

import dataclasses
import json
import math
import os
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from pydrake.geometry import Meshcat

from gsp_drake import files
from gsp_drake.control.base import LegController
from gsp_drake.control.registry import make_controller, read_parameters_file
from gsp_drake.errors import RunFailedError, in_words, refusing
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
from gsp_drake.hardware.over_lcm import simulate_over_lcm
from gsp_drake.hardware.realtime import RealtimeSettings, realtime_settings
from gsp_drake.hardware.station_program import StationRun, build_hardware_station
from gsp_drake.hardware.timing import Timing
from gsp_drake.lcmtypes import lcmt_gsp_status
from gsp_drake.metrics import run_metrics
from gsp_drake.simulation import plots, replay
from gsp_drake.simulation.closed_loop import ClosedLoop, Run, build_closed_loop, simulate
from gsp_drake.simulation.scenarios import ScenarioConfig, load_scenario

DEFAULT_WAIT_S = 30.0
PROPOSED_CONTROLLER = "finite_time_smc"  # the paper's (Sec. 3.2): when none is named
Warn = Callable[[str], None]


class LinkError(RunFailedError):
    """A run that failed (no controller, the station gone, the platform driven past its
    limits): one line, exit status 1."""


def stderr_warning(line: str) -> None:
    """The default ``warn``: ``gsp-drake: LINE`` on stderr."""
    print(f"gsp-drake: {line}", file=sys.stderr, flush=True)


def stdout_progress(line: str) -> None:
    """The default ``say``: ``gsp-drake: LINE`` on stdout."""
    print(f"gsp-drake: {line}", flush=True)


def link_key(url: str, key_file: str | None = None, *,
             insecure: bool = False) -> tuple[bytes | None, str]:
    """The key for ``url`` and a warning line ("" for none): over udpm:// a key is needed
    unless ``insecure``; memq:// (one process) needs none but may have one. ValueError (one
    line) for a key file that cannot be used, or a udpm:// bus with neither."""
    if key_file is not None:
        if insecure:
            raise ValueError("`key_file` and `insecure`: give one of them")
        return read_key(key_file), ""
    if url.startswith("memq"):
        return None, ""
    if not insecure:
        raise ValueError(f"lcm_url = {url!r}: the bus is open to every process on this host: "
                         "give `key_file` FILE (`write_key` writes one; give both "
                         "programs the same) or `insecure`")
    return None, (f"warning: `insecure`: the messages on {url} are not authenticated; any "
                  "process on this host can read them and command the platform")


def load_program_scenario(scenario: str | ScenarioConfig, *, overlay: str | None = None,
                          duration: float | None = None,
                          lcm_url: str | None = None) -> ScenarioConfig:
    """The scenario (a shipped name, a YAML file or a ``ScenarioConfig``) with ``overlay``,
    ``duration`` and ``lcm_url`` applied (ValueError)."""
    if isinstance(scenario, ScenarioConfig):
        if overlay is not None:
            raise ValueError("`overlay` goes with a scenario's name or file, not with a "
                             "ScenarioConfig (use its with_overrides)")
        config = scenario
    else:
        config = load_scenario(scenario, overlay=overlay)
    changes: dict[str, Any] = {}
    if duration is not None:
        changes["duration"] = duration
    if lcm_url is not None:
        changes["lcm_url"] = lcm_url
    return config.with_overrides(**changes) if changes else config


@dataclasses.dataclass
class Prepared:
    """What a program checked before it runs: the scenario, the key (None: none), the warning
    lines to give at the start, the real-time settings, the output folder."""

    scenario: ScenarioConfig
    key: bytes | None
    warnings: list[str]
    settings: RealtimeSettings
    out: Path


def prepare(scenario: str | ScenarioConfig, *, out: str | Path, overlay: str | None = None,
            duration: float | None = None, lcm_url: str | None = None,
            allow_network: bool = False, key_file: str | None = None, insecure: bool = False,
            settings: RealtimeSettings | None = None) -> Prepared:
    """What both programs check before anything runs, each refusal one line (ValueError): the
    scenario; the bus (a URL that leaves the host without ``allow_network``, that LCM cannot
    open, or with no multicast route here); the key (``key_file``, or ``insecure`` over
    udpm://); the real-time settings (a CPU not available here); the output folder."""
    config = load_program_scenario(scenario, overlay=overlay, duration=duration,
                                   lcm_url=lcm_url)
    warnings = [check_lcm_url(config.lcm_url, allow_network=allow_network)]
    if config.lcm_url.startswith("memq"):
        raise ValueError(f"lcm_url = {config.lcm_url!r}: memq:// is a bus inside one "
                         "process; the two programs need udpm:// (or run both in one "
                         "process: `simulate_over_lcm`)")
    key, warning = link_key(config.lcm_url, key_file, insecure=insecure)
    warnings.append(warning)
    settings = settings if settings is not None else RealtimeSettings()
    preflight.check_cpus(cpu=settings.cpu, helper_cpu=settings.helper_cpu)
    preflight.check_lcm_opens(config.lcm_url)
    folder = files.writable_folder(out, "`out`")
    return Prepared(config, key, [w for w in warnings if w], settings, folder)


def controller_from(scenario: ScenarioConfig, *, controller: str | None = None,
                    parameters: str | Path | None = None) -> tuple[LegController, str]:
    """(the controller, its name): ``controller`` (a reference) with ``parameters`` (a YAML
    file, as ``gsp-drake tune`` writes) over the scenario's parameters for it, or the
    scenario's controller, or, when it names none, the paper's proposed one
    (``PROPOSED_CONTROLLER``; ``chosen_controller`` says which): one reading of those options
    for simulate and control."""
    name = controller or (scenario.controller.name if scenario.controller else None) or \
        PROPOSED_CONTROLLER
    values = dict(scenario.controller.parameters) if scenario.controller and \
        scenario.controller.name == name else {}
    if parameters:
        values.update(read_parameters_file(parameters, name)[1])
    return make_controller(name, **values), name


def chosen_controller(scenario: ScenarioConfig, controller: str | None) -> str:
    """Why ``controller_from`` chose its controller, in words: "" for one given, "the
    scenario's" or "the paper's proposed controller: the scenario names none"."""
    if controller:
        return ""
    if scenario.controller is not None and scenario.controller.name:
        return "the scenario's"
    return "the paper's proposed controller: the scenario names none"


def hardware_sim(scenario: str | ScenarioConfig, *, out: str | Path,
                 overlay: str | None = None, duration: float | None = None,
                 lcm_url: str | None = None, allow_network: bool = False,
                 key_file: str | None = None, insecure: bool = False,
                 settings: RealtimeSettings | None = None, wait: float = DEFAULT_WAIT_S,
                 warn: Warn = stderr_warning, say: Warn = stdout_progress) -> dict:
    """``gsp-drake hardware-sim``: everything checked first (``prepare``, whose keywords these
    are; ``InputError``), the warnings given to ``warn``, then ``run_hardware_sim`` (``wait``:
    s for a controller to answer status 0; 0: start at once, holding until commands come;
    ``say``: where its progress lines go); returns station.json's metrics."""
    with refusing():
        if not (math.isfinite(wait) and wait >= 0):
            raise ValueError(f"`wait` must be a number >= 0, got {wait!r}")
        ready = prepare(scenario, out=out, overlay=overlay, duration=duration,
                        lcm_url=lcm_url, allow_network=allow_network, key_file=key_file,
                        insecure=insecure, settings=settings)
    for line in ready.warnings:
        warn(line)
    return run_hardware_sim(ready.scenario, out=ready.out, wait=wait, settings=ready.settings,
                            key=ready.key, say=say)


def control(scenario: str | ScenarioConfig, *, out: str | Path, controller: str | None = None,
            parameters: str | Path | None = None, overlay: str | None = None,
            duration: float | None = None, lcm_url: str | None = None,
            allow_network: bool = False, key_file: str | None = None, insecure: bool = False,
            settings: RealtimeSettings | None = None, wait: float = DEFAULT_WAIT_S,
            warn: Warn = stderr_warning, say: Warn = stdout_progress) -> dict:
    """``gsp-drake control``: everything checked first (``prepare``, whose keywords these
    are, and ``controller_from``; ``InputError``), the warnings given to ``warn``, then
    ``run_control`` (``wait``: s for the station's first status; ``say``: where its progress
    lines go); returns control.json's metrics."""
    with refusing():
        if not wait > 0:
            raise ValueError(f"`wait` must be positive, got {wait!r}")
        ready = prepare(scenario, out=out, overlay=overlay, duration=duration,
                        lcm_url=lcm_url, allow_network=allow_network, key_file=key_file,
                        insecure=insecure, settings=settings)
        leg_controller, name = controller_from(ready.scenario, controller=controller,
                                               parameters=parameters)
    for line in ready.warnings:
        warn(line)
    return run_control(ready.scenario, leg_controller, name, out=ready.out, wait=wait,
                       settings=ready.settings, key=ready.key, say=say)


@dataclasses.dataclass
class Simulation:
    """What ``simulate_scenario`` checked and built before it runs."""

    scenario: ScenarioConfig
    controller: LegController
    name: str
    out: Path
    loop: ClosedLoop | None  # None: over LCM
    meshcat: Meshcat | None
    realtime: float | None
    lcm_url: str
    key: bytes | None
    warnings: list[str]


@dataclasses.dataclass
class SimulationResult:
    """A finished ``simulate_scenario``: its metrics, the metrics file and the others."""

    metrics: dict
    metrics_path: Path
    written: list[Path]


def simulate_scenario(scenario: str | ScenarioConfig, *, out: str | Path,
                      overlay: str | None = None, geometry: str | Path | None = None,
                      controller: str | None = None, parameters: str | Path | None = None,
                      html: bool = False, meshcat: bool = False, realtime: float | None = None,
                      over_lcm: bool = False, lcm_url: str | None = None,
                      key_file: str | None = None, insecure: bool = False,
                      warn: Warn = stderr_warning) -> SimulationResult:
    """``gsp-drake simulate``: one scenario with one controller (``controller_from``), in this
    process (``realtime``: paced at that rate; ``meshcat``: served, paced at real time) or,
    with ``over_lcm``, the station and the controller over LCM in lockstep (``lcm_url``,
    default memq://, with its key); writes STEM.npz, STEM.png (and replay.html with ``html``)
    and, last, STEM.json in ``out``. ``InputError`` before any work; a run that diverged
    writes its status and signals and ends in ``RunFailedError``."""
    with refusing():
        plan = _check_simulation(scenario, out=out, overlay=overlay, geometry=geometry,
                                 controller=controller, parameters=parameters,
                                 meshcat=meshcat, realtime=realtime, over_lcm=over_lcm,
                                 lcm_url=lcm_url, key_file=key_file, insecure=insecure)
    if plan.meshcat is not None:
        print(f"Meshcat: open {plan.meshcat.web_url()} to watch the run (paced at "
              f"{plan.realtime:g}x real time)", flush=True)
    over = f" over LCM ({plan.lcm_url}, station and controller in lockstep)" \
        if plan.loop is None else ""
    for line in plan.warnings:
        warn(line)
    why = chosen_controller(plan.scenario, controller)
    print(f"simulating {plan.scenario.name} with {plan.name}{f' ({why})' if why else ''} "
          f"({plan.scenario.duration} s){over} ...", flush=True)
    return _run_simulation(plan, html=html)


def _legs(values: list[float], unit: str, digits: str = ".3g") -> str:
    """Six legs' values as "MEAN (worst leg MAX) UNIT"."""
    mean, worst = sum(values) / len(values), max(values)
    return f"{mean:{digits}} (worst leg {worst:{digits}}) {unit}"


def simulation_summary(result: SimulationResult) -> str:
    """A finished run in a few lines: its status, the key metrics (mean and worst leg), its
    events and the files written (``gsp-drake simulate`` prints it; the whole metrics are
    in ``metrics_path``)."""
    m = result.metrics
    settled = [v for v in m["convergence_time_steps"] if v is not None]
    steps = f", in {_legs(settled, 'steps', '.0f')}" if settled else ""
    events = {name: sorted({e["leg"] for e in found}) for name, found in m["events"].items()
              if found}
    lines = [
        f"status {m['status']}: {m['simulated_time_s']:g} s simulated in "
        f"{m['sim_wall_time_s']:.2f} s",
        f"average tracking error {_legs(m['average_tracking_error_m'], 'm')}; "
        f"peak in the last 1 s {_legs(m['peak_tracking_error_final_1s_m'], 'm')}",
        f"control effort {_legs(m['control_effort_N2s'], 'N² s')}; force total variation "
        f"{_legs(m['force_total_variation_N'], 'N')}",
        f"settled: {len(settled)} of 6 legs{steps}",
        f"margins: least stroke margin {1e3 * min(m['margins']['min_stroke_margin_m']):.1f} "
        f"mm; condition number up to {m['margins']['max_condition_number']:.3g}",
        "events: " + ("; ".join(f"{name} on legs {', '.join(map(str, legs))}"
                                for name, legs in events.items()) or "none"),
    ]
    if m.get("max_fk_position_error_m") is not None:
        lines.append(f"FK estimate error: up to {m['max_fk_position_error_m']:.3g} m")
    paths = [result.metrics_path, *result.written]
    lines.append(f"wrote {', '.join(str(p) for p in paths)}")
    return "\n".join(lines)


def _check_simulation(scenario: str | ScenarioConfig, *, out: str | Path,
                      overlay: str | None, geometry: str | Path | None,
                      controller: str | None, parameters: str | Path | None, meshcat: bool,
                      realtime: float | None, over_lcm: bool, lcm_url: str | None,
                      key_file: str | None, insecure: bool) -> Simulation:
    """Every check of ``simulate_scenario`` (ValueError), the loop built (which refuses what
    only the Diagram can check: a trajectory past the stroke)."""
    config = load_program_scenario(scenario, overlay=overlay)
    if geometry:
        config = config.with_overrides(geometry=str(Path(geometry).resolve()))
        config.load_geometry()  # refused by name now, not when the Diagram is built
    leg_controller, name = controller_from(config, controller=controller,
                                           parameters=parameters)
    folder = files.writable_folder(out, "`out`")
    if over_lcm and (meshcat or realtime):
        raise ValueError("`over_lcm` steps the station and the controller in lockstep: "
                         "`meshcat` and `realtime` do not apply (`hardware_sim` and "
                         "`control` run at real time)")
    url, key, warnings = "memq://", None, []
    if over_lcm:
        url = lcm_url or "memq://"
        warnings = [check_lcm_url(url)]
        key, warning = link_key(url, key_file, insecure=insecure)
        warnings.append(warning)
        preflight.check_lcm_opens(url)
    elif lcm_url or key_file or insecure:
        raise ValueError("`lcm_url`, `key_file` and `insecure` go with `over_lcm`")
    viewer = Meshcat() if meshcat else None
    rate = 1.0 if viewer is not None and realtime is None else realtime
    loop = None if over_lcm else build_closed_loop(config, leg_controller, meshcat=viewer)
    return Simulation(config, leg_controller, name, folder, loop, viewer, rate, url, key,
                      [w for w in warnings if w])


def _run_simulation(plan: Simulation, *, html: bool) -> SimulationResult:
    """Runs the checked plan and writes its files (the metrics JSON last: a metrics file
    always has its signals beside it)."""
    out, loop = plan.out, plan.loop
    if loop is None:
        with refusing():
            over = simulate_over_lcm(plan.scenario, plan.controller, controller_name=plan.name,
                                     key=plan.key, lcm_url=plan.lcm_url)
        run = over.run
        files.write_json(out / "timing.json", over.controller_timing.to_dict())
    else:
        run = simulate(loop, realtime_rate=plan.realtime)
    metrics, signals = run_metrics(run)
    if loop is None:
        metrics["link"] = {"station": over.station_timing.to_dict(),
                           "controller": over.controller_timing.to_dict()}
    stem = f"{plan.scenario.name}_{file_stem(plan.name)}"
    files.save_npz(out / f"{stem}.npz", **signals)
    if metrics["status"] != "ok":
        files.write_json(out / f"{stem}.json", metrics)
        where = "station: " if loop is None else ""  # over LCM: the station's own line
        raise RunFailedError(f"{where}the run diverged at t = "
                             f"{metrics['diverged_at_s']:.4f} s "
                             f"({metrics['signal']}): {metrics['message']}; wrote "
                             f"{out / (stem + '.json')} (status, no metrics) and the "
                             "signals up to then")
    plots.plot_run(signals, out / f"{stem}.png", f"{plan.scenario.name}: {plan.name}")
    written = [out / f"{stem}.npz", out / f"{stem}.png"]
    if html:
        replay.write_replay(run, out / "replay.html")
        written.append(out / "replay.html")
    files.write_json(out / f"{stem}.json", metrics)
    return SimulationResult(metrics, out / f"{stem}.json", written)


def file_stem(reference: str) -> str:
    """A controller reference as a file name part (``mypkg.control:MyController`` ->
    ``mypkg.control-MyController``)."""
    return "".join(c if c.isalnum() or c in "._-" else "-" for c in reference)


def _signal_name(stop: KeyboardInterrupt) -> str:
    """"SIGTERM" for the CLI's ``Terminated``, else "SIGINT"."""
    return "SIGTERM" if "SIGTERM" in getattr(stop, "signal_name", "") else "SIGINT"


def run_hardware_sim(scenario: ScenarioConfig, *, out: Path, wait: float,
                     settings: RealtimeSettings, key: bytes | None = None,
                     say: Warn = stdout_progress) -> dict:
    """The station program: waits for a controller, runs paced at real time, writes
    ``station.json`` (``simulate``'s metrics, its ``status`` in words), ``station.npz``,
    ``station.png`` and ``timing.json`` in ``out``; returns the metrics. Ctrl-C / SIGTERM end
    the run early, the files written all the same ("interrupted at t = ..."; then
    re-raised); a run that diverged, or held for want of a valid command, ends in
    ``LinkError`` after its files are written. ``say``: where its progress lines go."""
    out = Path(out)
    hardware = build_hardware_station(scenario, realtime=True, key=key)
    run = StationRun(hardware, bus=Bus(scenario.lcm_url))
    on_step = _watch(run, say)
    say(f"station: {scenario.name} on {scenario.lcm_url} ("
        f"{'authenticated' if key is not None else 'NOT authenticated'}): publishing status "
        f"0, waiting up to {wait:g} s for a controller (`control` with the same scenario on "
        "the same bus)")
    interrupted = None
    applied: dict = {}
    try:
        with realtime_settings(settings) as applied:
            answered = run.start(wait=wait) if wait > 0 else run.start()
            if not answered and wait > 0:
                raise LinkError(f"no controller answered status 0 within {wait:g} s on "
                                f"{scenario.lcm_url}: is `control` running on that "
                                "bus (with the same `key_file`)?")
            say(f"station: running {scenario.duration:g} s at real time "
                f"(settings {json.dumps(applied)})")
            run.run_realtime(scenario.duration, wait=settings.wait or "yield",
                             on_step=on_step)
    except KeyboardInterrupt as stop:
        interrupted = stop
        run.interrupted = _signal_name(stop)
    result, timing = run.finish()
    timing.notes.update(_switch_notes(applied))
    metrics = write_station_outputs(result, timing, out, "station", status=run.outcome())
    _say_station_summary(result, timing, metrics, out, say)
    if interrupted is not None:
        raise interrupted
    if result.status != "ok":
        raise LinkError(f"station: the run diverged at t = {metrics['diverged_at_s']:.4f} s "
                        f"({metrics['signal']}): {metrics['message']} (wrote "
                        f"{out / 'station.json'})")
    if metrics["status"] != "ok":
        raise LinkError(f"station: {metrics['status']} (wrote {out / 'station.json'})")
    return metrics


def _say_station_summary(result: Run, timing: Timing, metrics: dict, out: Path,
                         say: Warn) -> None:
    """The station's last line: how it ended, its cycles, refusals and files."""
    others = timing.notes["other_controllers"]
    refused = timing.notes["refused_total"] + timing.notes["dropped_over_rate"]
    say(f"station: {metrics['status']} at t = {result.signals['time'][-1]:.3f} s "
        f"({timing.notes['stop_reason']}); {timing.cycles} cycles with a command, "
        f"{timing.on_time_share:.2%} answered in time, {timing.missed} held for want of a "
        f"fresh one; {refused} messages refused"
        f"{'; refused other controllers ' + ', '.join(others) if others else ''}; wrote "
        f"{out / 'station.json'}, station.npz, station.png, timing.json")


def _watch(run: StationRun, say: Warn) -> Callable[[StationRun], bool]:
    """An ``on_step`` that says (``say``) when the station starts and stops holding (and why),
    when another controller is refused, and when a protective stop trips."""
    decision = run.gate.decision
    holding_at, protective_at, bits_at = (LINK_STATUS.index(name) for name in (
        "holding", "protective_stop", "fault_bits"))
    state = {"hold": False, "other": 0, "protective": False}
    no_command = lcmt_gsp_status.FAULT_NO_COMMAND
    reader = run.reader

    def on_step(run: StationRun) -> bool:
        holding = bool(decision[holding_at])
        bits = int(decision[bits_at])
        if decision[protective_at] and not state["protective"]:
            state["protective"] = True
            say(f"station: t = {run.time:.3f} s: PROTECTIVE STOP (a leg beyond "
                "velocity_limit or within stroke_margin of an end): the drives hold until "
                "the controller re-arms them (hold, then run)")
        elif not decision[protective_at] and state["protective"]:
            state["protective"] = False
            say(f"station: t = {run.time:.3f} s: re-armed")
        if holding and not state["hold"] and not bits & no_command:
            state["hold"] = True
            why = "no fresh command (older than command_expire)" if bits & \
                lcmt_gsp_status.FAULT_COMMAND_EXPIRED else "a hold command" if bits & \
                lcmt_gsp_status.FAULT_HOLD_COMMANDED else "a protective stop"
            say(f"station: t = {run.time:.3f} s: {why}: the drives hold the platform")
        elif not holding and state["hold"]:
            state["hold"] = False
            say(f"station: t = {run.time:.3f} s: fresh commands again: running")
        others = reader.counts["refused_other_controller"]
        if others and not state["other"]:
            state["other"] = others
            say(f"station: t = {run.time:.3f} s: refusing another controller's commands "
                "(the session is owned)")
        return True

    return on_step


def write_station_outputs(result: Run, timing: Timing, out: Path, stem: str, *,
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


def run_control(scenario: ScenarioConfig, controller: LegController, name: str, *,
                out: Path, wait: float, settings: RealtimeSettings,
                key: bytes | None = None, say: Warn = stdout_progress) -> dict:
    """The controller program: answers statuses until the station stops (exit 0) or the link
    breaks (``LinkError``, after sending ``hold``); writes ``control.json`` (tracking as the
    controller saw it, its counts), ``control.npz`` and ``timing.json`` in ``out``. Ctrl-C /
    SIGTERM: sends ``hold``, writes its files, re-raised (exit 130 / 143). ``say``: where its
    progress lines go."""
    out = Path(out)
    bus = Bus(scenario.lcm_url)
    node = ControllerNode(scenario, controller, lcm=bus, controller_name=name, key=key)
    say(f"control: {name} on {scenario.lcm_url} ("
        f"{'authenticated' if key is not None else 'NOT authenticated'}), waiting up to "
        f"{wait:g} s for the station")
    failure: LinkLostError | None = None
    interrupted: KeyboardInterrupt | None = None
    applied: dict = {}
    started = time.monotonic()
    try:
        with realtime_settings(settings) as applied:
            _answer_statuses(node, scenario, settings, wait=wait, started=started,
                             applied=applied, say=say)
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
        metrics["message"] = in_words(str(failure))
    elif interrupted is not None:
        metrics["status"] = (f"interrupted at status {node.last_sequence} "
                             f"({_signal_name(interrupted)}): sent hold")
    _write_control_outputs(node, timing, metrics, out, say)
    if interrupted is not None:
        raise interrupted
    if failure is not None:
        raise LinkError(f"control: {failure}")
    return metrics


def _answer_statuses(node: ControllerNode, scenario: ScenarioConfig,
                     settings: RealtimeSettings, *, wait: float, started: float,
                     applied: dict, say: Warn) -> None:
    """The controller's loop: polls the bus until the station stops; ``LinkLostError`` when
    no status came within ``wait`` s of ``started`` (time.monotonic), or none for the link's
    ``status_timeout``."""
    link = scenario.hardware
    announced = False
    mode = settings.wait or "sleep"
    timeout_ms = 10 if mode == "sleep" else 0
    while not node.station_stopping:
        if not node.poll(timeout_ms) and mode == "yield":
            os.sched_yield()
        now = time.perf_counter()
        if node.last_received is None:
            if time.monotonic() - started > wait:
                raise LinkLostError(f"no status from the station within {wait:g} s "
                                    f"on {scenario.lcm_url} (with the same `key_file`?)")
            continue
        if not announced:
            announced = True
            say(f"control: statuses from the station; answering each (settings "
                f"{json.dumps(applied)})")
        if now - node.last_received > link.status_timeout:
            node.send_hold()
            raise LinkLostError(f"no status for {link.status_timeout:g} s "
                                "(status_timeout): sent hold")


def _write_control_outputs(node: ControllerNode, timing: Timing, metrics: dict,
                           out: Path, say: Warn) -> None:
    """control.npz, timing.json and, last, control.json; the controller's last line."""
    rows = node.rows()
    files.save_npz(out / "control.npz", **{k: np.asarray(v) for k, v in vars(rows).items()})
    files.write_json(out / "timing.json", timing.to_dict())
    files.write_json(out / "control.json", {**metrics, "timing": timing.to_dict()})
    refused = sum(node.counts[k] for k in ("refused", "refused_unauthenticated",
                                           "refused_session", "refused_ahead"))
    say(f"control: {len(rows.time)} statuses answered, latency p50 "
        f"{_us(timing.latency_p50_s)} p99 {_us(timing.latency_p99_s)} max "
        f"{_us(timing.latency_max_s)}, {timing.on_time_share:.2%} within the period, "
        f"{refused} statuses refused; wrote {out / 'control.json'}, control.npz, "
        "timing.json")


def _switch_notes(applied: dict) -> dict:
    """timing.json's ``loop_voluntary_switches`` and ``loop_involuntary_switches``: how often
    the loop's thread waited, and was preempted, during the run (where the OS says)."""
    return {f"loop_{kind}_switches": applied[f"{kind}_switches"]
            for kind in ("voluntary", "involuntary") if f"{kind}_switches" in applied}


def _us(seconds: float | None) -> str:
    return "-" if seconds is None else f"{seconds * 1e6:.0f} us"
