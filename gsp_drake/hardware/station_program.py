"""``gsp-drake hardware-sim``: the station alone behind the LCM link, what a real platform's
driver is. Every control period it publishes an ``lcmt_gsp_status`` on ``GSP_STATUS`` and
applies the newest valid ``lcmt_gsp_command`` from ``GSP_COMMAND``.

    bus --> CommandReader (tags, session, owner, rate, expiry) --> CommandGate (compiled:
    the command or the hold, the safety envelope) --> leg_force_command --> station
    station readings --> status (signed) --> bus

The station's Diagram is the plant, its sensors and drives; the gate and the status are
computed between its steps, in one compiled kernel and a few packed bytes (a Python
``LeafSystem`` per cycle costs 10-30 us each, and a Drake subscriber keeps only the newest
message, so a refused packet would displace a valid one). The forces go in through a
fixed input and a ``PassThrough``, which the loggers read, as they read ``link_status``.

A cycle k (``StationRun.cycle``) steps from t_(k-1) to t_k with the decision made at the end
of the cycle before, publishes status k, then reads the bus: the answers to status k-1, which
had the whole period to come, and decides cycle k. So a command answering status k reaches
the drives at step k+1 (one step of actuation delay, as on a real bus). Start: status 0 is
published (again every 20 ms) until a controller answers it; the step at t_0 holds. End: at
the duration, on the owner's ``stop`` command, or a divergence; the last status has
``FAULT_STOPPING``. Status k's fault bits are the gate's at t_k before this cycle's answers,
and the refusals since status k-1.
"""

import dataclasses
import os
import time
import typing
from collections.abc import Callable
from typing import Any

import numpy as np
from pydrake.lcm import DrakeLcm
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator
from pydrake.systems.framework import Context, Diagram, DiagramBuilder
from pydrake.systems.primitives import Multiplexer, PassThrough, VectorLogSink

from gsp_drake.errors import DivergenceError
from gsp_drake.geometry import GspGeometry
from gsp_drake.hardware.bus import Bus
from gsp_drake.hardware.command_reader import CommandReader
from gsp_drake.hardware.gate import (
    COUNTS,
    DECISION,
    LINK_STATUS,
    CommandGate,
    GateParameters,
    GateScratch,
)
from gsp_drake.hardware.gate import S as GATE_STATE
from gsp_drake.hardware.messages import (
    COMMAND_CHANNEL,
    STATUS_CHANNEL,
    RealtimeClock,
    encode_status,
    new_identity,
    utime_of,
)
from gsp_drake.hardware.timing import Timing, timing_from
from gsp_drake.lcmtypes import lcmt_gsp_status
from gsp_drake.model.dynamics import make_leg_space_model
from gsp_drake.model.plant import GspPlant
from gsp_drake.simulation.closed_loop import Run, check_within_stroke, collect_signals
from gsp_drake.simulation.scenarios import (
    HardwareLinkConfig,
    ScenarioConfig,
    desired_samples,
    run_steps,
)
from gsp_drake.stack.desired_trajectory import DesiredSamples
from gsp_drake.station.builder import LOOP_GAP_LIMIT_M, Station, add_station
from gsp_drake.station.context import station_context
from gsp_drake.station.disturbance import PlatformDisturbance
from gsp_drake.station.drives.config import Drive
from gsp_drake.station.loggers import add_station_loggers

HANDSHAKE_PERIOD_S = 0.02
# gate.decision's entries by name
_BITS, _APPLIED, _HOLDING, _STOP = (DECISION.index(name) for name in (
    "fault_bits", "applied_sequence", "holding", "stop"))
PROTECTIVE_STOP = GATE_STATE["protective_stop"]  # the gate's state index
# The least time (in periods) a station leaves its controller between publishing a status and
# its next step, which reads the answer: after a late step its time slips (a missed cycle)
# instead of running the next step at once, before the controller could answer.
ANSWER_WINDOW = 0.6
# Sleeping, the station wakes this long before a cycle is due and spins the rest: waking from
# sleep costs ~200 us here (scripts/realtime_benchmark.py), and the CPU stays idle for the
# rest of the wait (two processes spinning on two CPUs leave the kernel none).
SPIN_BEFORE_DEADLINE = 0.3e-3
# The station's readings, one vector: what the status carries and the gate reads.
READINGS = {"leg_lengths": slice(0, 6), "leg_velocities": slice(6, 12),
            "drive_currents": slice(12, 18), "status": slice(18, 30)}


@dataclasses.dataclass
class HardwareStation:
    """The station's Diagram and what a run needs (the same attributes as a ``ClosedLoop``:
    ``collect_signals`` and ``gsp_drake.metrics.run_metrics`` read it). ``desired``: the scenario's
    desired samples, for the metrics only (the station does not use them: its controller has
    its own). ``key``: the bus's key (None: no tags, memq:// or --insecure)."""

    diagram: Diagram
    station: Station
    gate_parameters: GateParameters
    desired: DesiredSamples
    loggers: dict[str, VectorLogSink]
    scenario: ScenarioConfig
    geometry: GspGeometry
    lcm: DrakeLcm | None
    clock: RealtimeClock | None
    key: bytes | None = None
    controller_name: str = "over LCM"

    @property
    def gsp(self) -> GspPlant:
        return self.station.gsp

    @property
    def disturbance(self) -> PlatformDisturbance:
        return self.station.disturbance

    def default_context(self) -> Context:
        """The scenario's Context (seeded, its mass mismatch and drives), as a closed loop's."""
        return station_context(self.diagram, self.station, self.scenario.station_config(),
                               random_seed=self.scenario.random_seed)


def hold_inertia(geometry: GspGeometry, drive: Drive) -> np.ndarray:
    """The leg-space inertia the hold's gains are shaped by: the nominal model's at home
    (within 15 % of the true one over Case 2) with what the legs' ``drive`` adds to it
    (``hold_inertia``: an electric drive's reflected inertia on each leg), as a drive would
    be tuned at commissioning."""
    A = make_leg_space_model(geometry).evaluate(
        geometry.home_position, geometry.home_quaternion, np.zeros(6)).A
    A = drive.hold_inertia(A)
    return 0.5 * (A + A.T)


def gate_parameters(link: HardwareLinkConfig, *, time_step: float, geometry: GspGeometry,
                    drive: Drive) -> GateParameters:
    """The gate's numbers from a scenario's ``hardware`` section ``link``, the loop's
    ``time_step``, the platform and the legs' drive."""
    return GateParameters(
        period=time_step, command_expire=link.command_expire,
        hold_inertia=hold_inertia(geometry, drive),
        hold_frequency=link.hold_frequency, hold_damping_ratio=link.hold_damping_ratio,
        hold_integral=link.hold_integral, stroke_limits=tuple(geometry.stroke_limits),
        force_limit=link.force_limit if link.force_limit is not None else
        geometry.max_leg_force, velocity_limit=link.velocity_limit,
        stroke_margin=link.stroke_margin)


def build_hardware_station(scenario: ScenarioConfig, *, lcm: DrakeLcm | None = None,
                           realtime: bool = False, key: bytes | None = None
                           ) -> HardwareStation:
    """The station of ``scenario``, its messages signed and checked with ``key``; ``lcm``:
    an in-process bus (memq://) its runs use by default (over UDP a run is given a
    ``Bus``); ``realtime``: count the cycles it runs behind the wall clock
    (``missed_cycles`` in each status)."""
    geometry = scenario.load_geometry()
    desired = desired_samples(scenario, geometry)
    check_within_stroke(desired, geometry, scenario)
    builder = DiagramBuilder()
    station = add_station(builder, scenario.station_config(), geometry=geometry)
    forces = builder.AddNamedSystem("leg_force_command", PassThrough(6))
    builder.ExportInput(forces.get_input_port(), "leg_force_command")
    builder.Connect(forces.get_output_port(), station.port("leg_force_command"))
    link_status = builder.AddNamedSystem("link_status", PassThrough(len(LINK_STATUS)))
    builder.ExportInput(link_status.get_input_port(), "link_status")
    readings = builder.AddNamedSystem("readings", Multiplexer([6, 6, 6, 12]))
    for k, name in enumerate(READINGS):
        builder.Connect(station.port(name), readings.get_input_port(k))
    builder.ExportOutput(readings.get_output_port(), "readings")
    loggers = add_station_loggers(builder, station, time_step=scenario.time_step,
                                  leg_forces=forces.get_output_port(),
                                  extra={"link_status": link_status.get_output_port()},
                                  forced=True)
    diagram = builder.Build()
    diagram.set_name(f"hardware_station_{scenario.name}")
    clock = RealtimeClock() if realtime else None
    gate = gate_parameters(scenario.hardware, time_step=scenario.time_step, geometry=geometry,
                           drive=station.drive)
    return HardwareStation(diagram, station, gate, desired, loggers, scenario, geometry, lcm,
                           clock, key)


class _Settable:
    """A fixed input's vector, written in place (``GetMutableData`` marks what depends on it
    out of date; the values go straight into the vector's memory)."""

    def __init__(self, fixed: Any) -> None:
        self._fixed = fixed
        self.values = fixed.GetMutableData().get_mutable_value().get_mutable_value()

    def touch(self) -> None:
        self._fixed.GetMutableData()


@dataclasses.dataclass
class Hold:
    """An interval the station held (after the first command it applied): from ``start_s``
    to ``end_s`` (None: to the end), and why ("no valid command", "protective stop", "hold
    commanded")."""

    start_s: float
    end_s: float | None
    reason: str


class StationRun:
    """One run of a ``HardwareStation`` on ``bus``: ``start`` (publish status 0 and wait for
    a controller's answer), then ``cycle``/``advance_to`` (stepped, e.g. over memq) or
    ``run_realtime``, then ``finish`` (the last status, the run's signals and timing).
    ``session``: the station's session (default: a random one)."""

    def __init__(self, hardware: HardwareStation, context: Context | None = None, *,
                 bus: Bus | None = None, session: int | None = None) -> None:
        self.hardware = hardware
        scenario = hardware.scenario
        self.period = h = scenario.time_step
        self.context = context or hardware.default_context()
        self.simulator = Simulator(hardware.diagram, self.context)
        ApplySimulatorConfig(scenario.simulator_config, self.simulator)
        diagram = hardware.diagram
        self._forces = _Settable(diagram.GetInputPort("leg_force_command").FixValue(
            self.context, np.zeros(6)))
        self._link = _Settable(diagram.GetInputPort("link_status").FixValue(
            self.context, np.zeros(len(LINK_STATUS))))
        self._readings_port = diagram.GetOutputPort("readings")
        self._loggers = [(logger, logger.GetMyContextFromRoot(self.context))
                         for logger in hardware.loggers.values()]
        for logger, _ in self._loggers:  # no log grows (and copies) mid-run
            logger.FindMutableLog(self.context).Reserve(run_steps(scenario) + 2)
        self.bus = bus or Bus(drake_lcm=hardware.lcm)
        self.session = new_identity() if session is None else int(session)
        link = scenario.hardware
        self.reader = CommandReader(key=hardware.key, session=self.session, period=h,
                                    max_rate=link.max_command_rate,
                                    release_cycles=int(round(link.controller_release / h)))
        self.bus.subscribe(COMMAND_CHANNEL, self.reader.on_message)
        self.gate = CommandGate(hardware.gate_parameters)
        self._scratch = GateScratch()
        self._offsets = np.asarray(hardware.geometry.leg_reading_offsets, dtype=float)
        self._readings = np.zeros(30)
        self._true_lengths = np.zeros(6)
        self._gap_limit = LOOP_GAP_LIMIT_M
        self._clock = hardware.clock
        self.published = -1  # the last status sent
        self._last_status = b""
        self._bits = 0
        self._stop = False
        self.failure: DivergenceError | None = None
        self.stop_reason = ""
        self.interrupted = ""  # "SIGINT", "SIGTERM": the run was cut by a signal
        self.wall_time_s = 0.0
        self.cycle_s = np.zeros(0)  # the paced cycles' wall times (run_realtime)
        self.applied_at_step = np.zeros(0)  # the sequence each paced step applied
        self.holds: list[Hold] = []
        self._started = False  # a first valid command was applied

    @property
    def time(self) -> float:
        return self.context.get_time()

    def _read_station(self) -> None:
        """The readings at the context's time, and the true leg lengths (reading + offset)."""
        self._readings[:] = self._readings_port.Eval(self.context)
        np.add(self._readings[:6], self._offsets, out=self._true_lengths)

    def _status_bits(self, k: int) -> None:
        """The fault bits of status ``k``: the gate's at t_k before this cycle's answers (a
        decision from the committed state with no new command, not kept), the drives'
        current limits and the loop-closure gaps."""
        scratch = self._scratch
        scratch.candidate[0] = 0.0
        self.gate.decide(k, scratch.candidate, self._true_lengths, self._readings[6:12],
                         into=scratch)
        r = self._readings
        bits = int(scratch.decision[_BITS])
        if r[24:30].max() > 0.5:
            bits |= lcmt_gsp_status.FAULT_CURRENT_LIMITED
        if not r[18:24].max() <= self._gap_limit:
            bits |= lcmt_gsp_status.FAULT_LOOP_GAP
        self._bits = bits

    def _publish_status(self, k: int, *, stopping: bool = False) -> None:
        """Status ``k``: the readings, the bits of ``_status_bits`` and the refusals since
        the last status, signed. The cycle's last act: the controller's receive thread, woken
        by it, then runs while the station waits, not in the middle of its step."""
        r = self._readings
        bits = self._bits | self.reader.take_status_flags()
        if stopping:
            bits |= lcmt_gsp_status.FAULT_STOPPING
        missed = self._clock.missed(k * self.period, k, self.period) if self._clock else 0
        values = r.tolist()
        data = encode_status(utime=utime_of(k, self.period), sequence=k, session=self.session,
                             leg_lengths=values[0:6], leg_velocities=values[6:12],
                             drive_currents=values[12:18], fault_bits=bits, cycle_count=k,
                             missed_cycles=missed, key=self.hardware.key)
        self.bus.publish(STATUS_CHANNEL, data)
        self._last_status = data
        self.published = max(self.published, k)

    def _decide(self, k: int, *, answering_at_most: int, look_again: bool = False) -> bool:
        """Reads the bus and decides cycle ``k`` (the step from t_k) with the newest valid
        answer to a status up to ``answering_at_most``; ``look_again``: a last look before
        the step, which decides again only if a newer valid answer came. True if it
        decided."""
        reader = self.reader
        if not look_again:
            reader.new_cycle()
        self.bus.handle(0)
        reader.hold_releases = not self.gate.x[PROTECTIVE_STOP]
        candidate = reader.read(k, answering_at_most=answering_at_most,
                                published=self.published)
        if look_again and not candidate[0]:
            return False
        gate = self.gate
        gate.decide(k, candidate, self._true_lengths, self._readings[6:12], reader.flags)
        self._forces.values[:] = gate.force
        self._forces.touch()
        link = self._link.values
        link[:len(DECISION)] = gate.decision
        counts = reader.counts
        link[len(DECISION):] = [counts[name] for name in COUNTS]
        self._link.touch()
        self._stop = bool(gate.decision[_STOP])
        return True

    def start(self, *, wait: float | None = None, pump: Callable[[], None] | None = None
              ) -> bool:
        """Initializes (decides the step at t_0: a hold; publishes status 0) and waits up to
        ``wait`` s of wall time (None: don't wait) for a valid command answering it,
        publishing status 0 again every 20 ms; ``pump()`` (default: the bus's ``handle``)
        delivers messages. True if a controller answered."""
        self.simulator.Initialize()
        self._read_station()
        self._status_bits(0)
        self._decide(0, answering_at_most=-1)
        self.log()  # t_0: no command yet, the step at t_0 holds
        self._publish_status(0)
        if wait is None:
            return self.reader.answered_zero
        deadline = time.monotonic() + wait
        while True:
            if pump is not None:
                pump()
            self.bus.handle(int(HANDSHAKE_PERIOD_S * 1000) if pump is None else 0)
            self.reader.read(0, answering_at_most=-1, published=0)
            self.reader.new_cycle()
            if self.reader.answered_zero or time.monotonic() > deadline:
                break
            self.bus.publish(STATUS_CHANNEL, self._last_status)
            if pump is not None:
                time.sleep(0)
        return self.reader.answered_zero

    def cycle(self, k: int) -> bool:
        """Cycle ``k`` (from 1): steps from t_(k-1) to t_k with the decision of the cycle
        before, publishes status k, then reads the bus (the answers to status k-1, which had
        the whole period; an answer to status k, from a controller quicker than this read,
        waits for the next cycle: one step of delay, whatever the timing) and decides cycle
        k. False once the run has ended (diverged, or the owner's stop)."""
        if not self.advance_to(k * self.period):
            return False
        try:
            self._read_station()  # the loop-closure watchdog checks the gaps here
        except DivergenceError as error:
            self.failure = error
            self.stop_reason = f"diverged: {error}"
            return False
        self._status_bits(k)
        self._decide(k, answering_at_most=k - 1)
        self._note_hold(k)
        self.log()
        self._publish_status(k)
        if self._stop:
            self.stop_reason = "a stop command"
            return False
        return True

    def _note_hold(self, k: int) -> None:
        """Keeps the intervals the station held for want of a valid command (after the
        first one it applied)."""
        decision = self.gate.decision
        holding = decision[_HOLDING] != 0.0
        if not self._started:
            self._started = not holding
            return
        bits = int(decision[_BITS])
        reason = "" if not holding else "protective stop" if bits & \
            lcmt_gsp_status.FAULT_PROTECTIVE_STOP else "stop commanded" if bits & \
            lcmt_gsp_status.FAULT_STOPPING else "hold commanded" if bits & \
            lcmt_gsp_status.FAULT_HOLD_COMMANDED else "no valid command"
        last = self.holds[-1] if self.holds and self.holds[-1].end_s is None else None
        if last is not None and last.reason != reason:
            last.end_s = k * self.period
            last = None
        if reason and last is None:
            self.holds.append(Hold(k * self.period, None, reason))

    def log(self) -> None:
        """Samples the loggers (after the bus is read: a sample at t_k shows the command the
        step from t_k applies, and the gate's decision with it)."""
        for logger, context in self._loggers:
            logger.ForcedPublish(context)

    def advance_to(self, t: float) -> bool:
        """Steps to ``t`` with the decision made (the gate's state moves on with it); False
        once the run has ended (diverged or stopped)."""
        if self.failure is not None or self.stop_reason:
            return False
        self.gate.commit()
        start = time.perf_counter()
        try:
            self.simulator.AdvanceTo(t)
        except DivergenceError as error:
            self.failure = error
            self.stop_reason = f"diverged: {error}"
            return False
        except RuntimeError as error:  # the plant's own solver gave up: a divergence too
            self.failure = DivergenceError(
                f"the plant's step failed at t = {self.time:.4f} s: {error}".splitlines()[0],
                self.time, "plant")
            self.stop_reason = f"diverged: {self.failure}"
            return False
        finally:
            self.wall_time_s += time.perf_counter() - start
        return True

    def run_realtime(self, duration: float, *, wait: str = "yield",
                     on_step: Callable[["StationRun"], bool] | None = None) -> None:
        """Runs to ``duration`` paced at real time, ending early on a stop command, a
        divergence or ``stop_requested``: cycle k (``cycle``) starts at wall time t_(k-1),
        steps to t_k, publishes status k and reads the answers to status k-1 (which had the
        whole period); just before the step, a last look takes an answer to status k-2 that
        came late. A cycle starts at least ``ANSWER_WINDOW`` periods after the status before
        it (after a late cycle the station's time slips, a missed cycle, rather than run the
        next one before its controller could answer). ``wait``: "yield" spins calling
        ``sched_yield`` until a cycle is due (the CPU never idles, and a cycle after an idle
        CPU takes ~1.8x as long here, while any other runnable thread still gets the CPU);
        "sleep" sleeps until ``SPIN_BEFORE_DEADLINE`` before it and spins the rest; "spin"
        spins throughout (see scripts/realtime_benchmark.py).
        ``on_step(run)`` after each cycle: False ends the run."""
        h = self.period
        clock = self._clock or RealtimeClock()
        clock.start()
        if wait not in ("yield", "sleep", "spin"):
            raise ValueError(f"wait = {wait!r}: must be yield, sleep or spin")
        sleep, now, yield_cpu = time.sleep, time.perf_counter, os.sched_yield
        published = -np.inf
        steps = int(round(duration / h))
        self.cycle_s = cycle_s = np.full(steps, np.nan)
        # What each step applies, read as it starts (after the last look): the logs sample
        # after a cycle's read, before the last look can take a late answer.
        self.applied_at_step = applied = np.full(steps, np.nan)
        decision = self.gate.decision
        for k in range(1, steps + 1):
            deadline = clock.wall_of(k - 1, h)
            earliest = published + ANSWER_WINDOW * h
            if deadline < earliest:  # a late cycle (the OS, a slow step): the station's time
                clock.slip(earliest - deadline)  # slips rather than outrun its controller
                deadline = earliest
            if wait == "yield":
                while now() < deadline:
                    yield_cpu()
            else:
                left = deadline - now()
                if wait == "sleep" and left > SPIN_BEFORE_DEADLINE:
                    sleep(left - SPIN_BEFORE_DEADLINE)
                while now() < deadline:
                    pass
            # A last look for a late answer to status k-2 before the step that applies it.
            started = now()
            self._decide(k - 1, answering_at_most=k - 2, look_again=True)
            applied[k - 1] = decision[_APPLIED]
            if self._stop:
                self.stop_reason = "a stop command"
                break
            if not self.cycle(k):
                break
            published = now()
            cycle_s[k - 1] = published - started
            if on_step is not None and not on_step(self):
                break

    def finish(self) -> tuple[Run, Timing]:
        """The run (signals up to where it stopped, status ok or diverged) and its timing;
        publishes the last status (the next sequence, with ``FAULT_STOPPING``: a controller
        ends on it)."""
        if self.failure is None:
            self._read_station()
            self._status_bits(self.published + 1)
        self._publish_status(self.published + 1, stopping=True)
        if self.holds and self.holds[-1].end_s is None:
            self.holds[-1].end_s = self.time
        signals = collect_signals(self.hardware, self.context)
        run = Run(loop=self.hardware, signals=signals, wall_time_s=self.wall_time_s,
                  status="ok" if self.failure is None else "diverged", failure=self.failure)
        return run, self.timing(signals)

    def outcome(self) -> str:
        """The run's status in words: "ok"; "diverged"; "interrupted at t = ... s (SIGINT)";
        "held: no valid command from t = ... s" (or "protective stop", or "hold commanded")
        when the station ended holding, or held for want of a valid command for longer than
        ``controller_release`` (the controller lost the session: "... to t = ... s").
        """
        if self.failure is not None:
            return "diverged"
        if self.interrupted:
            return f"interrupted at t = {self.time:.3f} s ({self.interrupted})"
        release = self.hardware.scenario.hardware.controller_release
        for hold in self.holds:
            ended = hold.end_s is None or hold.end_s >= self.time - 0.5 * self.period
            if hold.reason == "stop commanded" or (ended and hold.reason == "hold commanded" and
                                                   self.stop_reason == "a stop command"):
                continue  # the owner stopped the run (holding first): as it asked
            if ended or (typing.cast(float, hold.end_s) - hold.start_s >= release and
                         hold.reason != "hold commanded"):
                until = "" if ended else f" to t = {hold.end_s:.3f} s"
                return f"held: {hold.reason} from t = {hold.start_s:.3f} s{until}"
        if not self._started and self.time > 0:
            return "held: no valid command from t = 0.000 s"
        return "ok"

    def timing(self, signals: dict[str, np.ndarray]) -> Timing:
        """The station's view of its cycles, from the first one with a command: on time when
        it applied the answer to the previous status; late when it applied an older (still
        fresh) command; missed when it held for want of a fresh one (expired). Latency: the
        applied command's age (station time minus the answered status's). Paced
        (``run_realtime``), read from what each step applied as it started, after the last
        look (an answer that came after the cycle's read but before the next step is on
        time); in lockstep, from the logs, which sample after a cycle's read."""
        link = signals["link_status"]
        applied = link[:, LINK_STATUS.index("applied_sequence")]
        age = link[:, LINK_STATUS.index("command_age_s")]
        bits = link[:, LINK_STATUS.index("fault_bits")].astype(np.int64)
        h = self.period
        cycle = np.rint(signals["time"] / h).astype(np.int64)
        started = np.flatnonzero(applied >= 0)
        reader, clock = self.reader, self._clock
        owner = reader.owners
        notes = {"commands_received": reader.received,
                 "commands_refused_on_bus": dict(sorted(reader.refused_by_reason.items())),
                 "station_missed_realtime_cycles":
                     int(clock.missed(-np.inf, -1)) if clock else 0,
                 **{name: int(value) for name, value in reader.counts.items()},
                 **self.gate.counts(),
                 "session": self.session, "authenticated": self.hardware.key is not None,
                 "controllers": [f"{c & (2 ** 64 - 1):016x}" for c in owner],
                 "other_controllers": sorted(f"{c & (2 ** 64 - 1):016x}"
                                             for c in reader.other_controllers),
                 "holds": [dataclasses.asdict(hold) for hold in self.holds],
                 "stop_reason": self.stop_reason or (
                     f"interrupted ({self.interrupted})" if self.interrupted
                     else "duration reached"),
                 "status": self.outcome()}
        cycle_s = self.cycle_s[np.isfinite(self.cycle_s)]
        if cycle_s.size:  # the wall time of each paced cycle: last look, step, publish, read
            notes.update({f"station_cycle_{name}_s": float(value) for name, value in (
                ("p50", np.percentile(cycle_s, 50)), ("p99", np.percentile(cycle_s, 99)),
                ("p999", np.percentile(cycle_s, 99.9)), ("max", cycle_s.max()))})
            # Cycles longer than the period, and how many of them came alone (the others
            # follow a long one: a burst): isolated ones are the host's stalls.
            over = np.flatnonzero(cycle_s > h)
            notes["station_cycles_over_period"] = int(over.size)
            notes["station_cycles_over_period_alone"] = int(
                np.count_nonzero(np.diff(over, prepend=-2) > 1))
        paced = np.isfinite(self.applied_at_step)
        if paced.any():
            step = np.flatnonzero(paced) + 1  # cycle j steps from t_(j-1) to t_j
            sequence = self.applied_at_step[paced]
            first = np.flatnonzero(sequence >= 0)
            if not first.size:
                return timing_from([], period=h, cycles=0, missed=0, late=0, notes=notes)
            step, sequence = step[first[0]:], sequence[first[0]:]
            answered = sequence >= 0
            age = (step - 1 - sequence) * h  # on time: the answer to status j-2, age h
            late = int(np.count_nonzero(answered & (sequence != step - 2)))
            return timing_from(age[answered], period=h * (1 + 1e-9), cycles=int(step.size),
                               missed=int(np.count_nonzero(~answered)), late=late,
                               notes=notes)
        if not started.size:
            return timing_from([], period=h, cycles=0, missed=0, late=0, notes=notes)
        k = slice(started[0], None)
        on_time = applied[k] == cycle[k] - 1
        expired = (bits[k] & lcmt_gsp_status.FAULT_COMMAND_EXPIRED) != 0
        late = int(np.count_nonzero((applied[k] >= 0) & ~on_time))
        answered = applied[k] >= 0
        return timing_from(age[k][answered], period=h * (1 + 1e-9),
                           cycles=int(on_time.size), missed=int(np.count_nonzero(expired)),
                           late=late, notes=notes)
