"""``gsp-drake hardware-sim``: the station alone behind the LCM link, what a real platform's
driver is. Every control period it publishes an ``lcmt_gsp_status`` on ``GSP_STATUS`` and
applies the newest ``lcmt_gsp_command`` from ``GSP_COMMAND`` (``simulation.lcm_link``).

    receiver: LcmInterfaceSystem -- LcmSubscriberSystem(GSP_COMMAND) --> command_message
    station:  command_message --> CommandGate --> station --> StatusSender
              --> LcmPublisherSystem(GSP_STATUS, every period)

The receiver is a Diagram of its own, read once a cycle, whose newest message is set on the
station's ``command_message`` input: Drake's subscriber takes a message in with an unrestricted
update of a step of zero length, which in the station's Diagram set its whole state again and
cost ~150 us of every 1 ms cycle (measured), and in its own costs ~20 us.

A cycle k (``StationRun.cycle``) steps from t_(k-1) to t_k with the command read at the end of
the cycle before, publishes status k, then reads the bus: the answers to status k-1, which
had the whole period to come. So a command answering status k reaches the drives at step
k+1 (one step of actuation delay, as on a real bus). Start: status 0 is published (again
every 20 ms) until a controller answers it; the step at t_0 holds. End: at the duration or
on a ``stop`` command; the last status has ``FAULT_STOPPING``. The status k goes out before
the bus is read, so its fault bits are the gate's before this cycle's answers; the loggers
sample after (``StationRun.log``).
"""

import dataclasses
import time
from collections.abc import Callable

import numpy as np
from pydrake.lcm import DrakeLcm
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator
from pydrake.systems.framework import Context, Diagram, DiagramBuilder, EventStatus
from pydrake.systems.lcm import LcmInterfaceSystem, LcmPublisherSystem, LcmSubscriberSystem
from pydrake.systems.primitives import VectorLogSink

from gsp_drake.errors import DivergenceError
from gsp_drake.geometry import GspGeometry
from gsp_drake.hardware.bus import Bus
from gsp_drake.hardware.timing import Timing, timing_from
from gsp_drake.kinematics.trajectories import PoseTrajectory
from gsp_drake.lcmtypes import lcmt_gsp_status
from gsp_drake.model.dynamics import make_leg_space_model
from gsp_drake.model.plant import GspPlant
from gsp_drake.simulation.closed_loop import (
    Run,
    add_station_loggers,
    check_within_stroke,
    collect_signals,
    run_steps,
    scenario_drives,
    station_context,
)
from gsp_drake.simulation.desired_trajectory import DesiredSamples
from gsp_drake.simulation.disturbance import PlatformDisturbance
from gsp_drake.simulation.drives import DriveParameters
from gsp_drake.simulation.lcm_link import (
    COMMAND_CHANNEL,
    LINK_STATUS,
    STATUS_CHANNEL,
    CommandGate,
    CommandSerializer,
    EncodedSerializer,
    RealtimeClock,
    Received,
    StatusSender,
    decode_command,
)
from gsp_drake.simulation.scenarios import ScenarioConfig
from gsp_drake.simulation.station import LOOP_GAP_LIMIT_M, Station, add_station

HANDSHAKE_PERIOD_S = 0.02
# The least time (in periods) a station leaves its controller between publishing a status and
# its next step, which reads the answer: after a late step its time slips (a missed cycle)
# instead of running the next step at once, before the controller could answer.
ANSWER_WINDOW = 0.6
# Sleeping, the station wakes this long before a cycle is due and spins the rest: waking from
# sleep costs ~200 us here (scripts/realtime_benchmark.py), and the CPU stays idle for the
# rest of the wait (two processes spinning on two CPUs leave the kernel none).
SPIN_BEFORE_DEADLINE = 0.3e-3


@dataclasses.dataclass
class HardwareStation:
    """The station's Diagram with its LCM systems, and what a run's metrics need (the same
    attributes as a ``ClosedLoop``: ``collect_signals`` and ``cases.run_metrics`` read it).
    ``desired``: the scenario's desired samples, for the metrics only (the station does not
    use them: its controller has its own)."""

    diagram: Diagram
    station: Station
    gate: CommandGate
    sender: StatusSender
    publisher: LcmPublisherSystem
    desired: DesiredSamples
    loggers: dict[str, VectorLogSink]
    scenario: ScenarioConfig
    geometry: GspGeometry
    lcm: DrakeLcm
    clock: RealtimeClock | None
    receiver: Diagram  # LcmInterfaceSystem + LcmSubscriberSystem(GSP_COMMAND)
    controller_name: str = "over LCM"

    @property
    def gsp(self) -> GspPlant:
        return self.station.gsp

    @property
    def disturbance(self) -> PlatformDisturbance:
        return self.station.disturbance

    def default_context(self) -> Context:
        """The scenario's Context (seeded, its mass mismatch and drives), as a closed loop's."""
        return station_context(self.diagram, self.station, self.scenario)


def hold_inertia(geometry: GspGeometry, drives: DriveParameters | None) -> np.ndarray:
    """The leg-space inertia the hold's gains are shaped by: the nominal model's at home
    (within 15 % of the true one over Case 2), plus the drives' reflected inertia on each
    leg, as a drive would be tuned at commissioning."""
    A = make_leg_space_model(geometry).evaluate(
        geometry.home_position, geometry.home_quaternion, np.zeros(6)).A
    if drives is not None:
        A = A + drives.reflected_inertia_kg * np.eye(6)
    return 0.5 * (A + A.T)


def build_hardware_station(scenario: ScenarioConfig, *, lcm: DrakeLcm,
                           realtime: bool = False) -> HardwareStation:
    """The station of ``scenario`` talking over ``lcm``; ``realtime``: count the cycles it
    runs behind the wall clock (``missed_cycles`` in each status)."""
    geometry = scenario.load_geometry()
    h = scenario.time_step
    desired = DesiredSamples.evaluate(PoseTrajectory(geometry, scenario.trajectory), h,
                                      run_steps(scenario) + 1)
    check_within_stroke(desired, geometry, scenario)
    builder = DiagramBuilder()
    station = add_station(builder, scenario, geometry=geometry, drives=scenario_drives(scenario))
    link = scenario.hardware
    gate = builder.AddNamedSystem("command_gate", CommandGate(
        period=h, command_expire=link.command_expire,
        hold_inertia=hold_inertia(geometry, scenario_drives(scenario)),
        hold_frequency=link.hold_frequency, hold_damping_ratio=link.hold_damping_ratio,
        hold_integral=link.hold_integral))
    builder.ExportInput(gate.command_message_input, "command_message")
    builder.Connect(station.port("leg_lengths"), gate.leg_lengths_input)
    builder.Connect(station.port("leg_velocities"), gate.leg_velocities_input)
    builder.Connect(gate.leg_force_command_output, station.port("leg_force_command"))
    clock = RealtimeClock() if realtime else None
    sender = builder.AddNamedSystem("status_sender", StatusSender(
        period=h, gap_limit=LOOP_GAP_LIMIT_M, clock=clock))
    for name in ("leg_lengths", "leg_velocities", "drive_currents"):
        builder.Connect(station.port(name), sender.GetInputPort(name))
    builder.Connect(station.port("status"), sender.station_status_input)
    builder.Connect(gate.link_status_output, sender.link_status_input)
    publisher = builder.AddNamedSystem("status_publisher", LcmPublisherSystem(
        STATUS_CHANNEL, EncodedSerializer(), lcm, publish_period=h))
    builder.Connect(sender.status_message_output, publisher.get_input_port())
    loggers = add_station_loggers(builder, scenario, station,
                                  leg_forces=gate.leg_force_command_output,
                                  extra={"link_status": gate.link_status_output}, forced=True)
    diagram = builder.Build()
    diagram.set_name(f"hardware_station_{scenario.name}")
    receiver = DiagramBuilder()
    interface = receiver.AddNamedSystem("lcm", LcmInterfaceSystem(lcm))
    subscriber = receiver.AddNamedSystem("command_subscriber", LcmSubscriberSystem(
        COMMAND_CHANNEL, CommandSerializer(), interface))
    receiver.ExportOutput(subscriber.get_output_port(), "command_message")
    receiver = receiver.Build()
    receiver.set_name("command_receiver")
    return HardwareStation(diagram, station, gate, sender, publisher, desired, loggers,
                           scenario, geometry, lcm, clock, receiver)


class StationRun:
    """One run of a ``HardwareStation``: ``start`` (publish status 0 and wait for a
    controller's answer), then ``advance_to`` (stepped, e.g. over memq) or ``run_realtime``,
    then ``finish`` (the last status, the run's signals and timing)."""

    def __init__(self, hardware: HardwareStation, context: Context | None = None, *,
                 count_bus: Bus | None = None):
        self.hardware = hardware
        self.context = context or hardware.default_context()
        self.simulator = Simulator(hardware.diagram, self.context)
        ApplySimulatorConfig(hardware.scenario.simulator_config, self.simulator)
        self._receiver_context = hardware.receiver.CreateDefaultContext()
        self._receiver = Simulator(hardware.receiver, self._receiver_context)
        self._receiver_time = 0.0
        self._newest = hardware.receiver.GetOutputPort("command_message")
        self._command = hardware.diagram.GetInputPort("command_message").FixValue(
            self.context, Received())
        self._loggers = [(logger, logger.GetMyContextFromRoot(self.context))
                         for logger in hardware.loggers.values()]
        self._answered = False
        self._commands = 0
        self._commands_read = 0  # self._commands at the last subscriber step
        self._seen_serial = 0  # the subscriber's newest message, last seen
        self._waiting: list[Received] = []  # messages not yet set on the input, in order
        self._refused: dict[str, int] = {}
        # A second subscription (Drake's subscriber keeps the newest message only): counts
        # every command, refusals by reason, and tells the start that a controller answered.
        # Over UDP on a bus of its own (``count_bus``: a DrakeLcm Python subscription holds
        # one message between reads), pumped every cycle.
        self._count_bus = count_bus
        if count_bus is not None:
            count_bus.subscribe(COMMAND_CHANNEL, self._on_command)
        else:
            hardware.lcm.Subscribe(COMMAND_CHANNEL, self._on_command)
        self.failure: DivergenceError | None = None
        self.stop_reason = ""
        self.wall_time_s = 0.0
        self.cycle_s = np.zeros(0)  # the paced cycles' wall times (run_realtime)
        self.applied_at_step = np.zeros(0)  # the sequence each paced step applied

    def _on_command(self, data):
        self._commands += 1
        command, why = decode_command(data)
        if command is None:
            self._refused[why] = self._refused.get(why, 0) + 1
        elif not self._answered:
            self._answered = command.status_sequence == 0

    def _count(self):
        if self._count_bus is not None:
            self._count_bus.handle(0)

    @property
    def time(self) -> float:
        return self.context.get_time()

    def start(self, *, wait: float | None = None, pump=None) -> bool:
        """Initializes (publishes status 0) and waits up to ``wait`` s of wall time (None:
        don't wait) for a command answering it, publishing status 0 again every 20 ms;
        ``pump()`` (default: this LCM's ``HandleSubscriptions``) delivers messages. True if a
        controller answered."""
        self._receiver.Initialize()
        self.simulator.Initialize()
        self.log()  # t_0: no command yet, the step at t_0 holds
        if wait is None:
            return self._answered
        deadline = time.monotonic() + wait
        publisher = self.hardware.publisher
        publisher_context = publisher.GetMyContextFromRoot(self.context)
        while not self._answered:
            if pump is not None:
                pump()
            else:
                self.hardware.lcm.HandleSubscriptions(int(HANDSHAKE_PERIOD_S * 1000))
            self._count()
            if self._answered or time.monotonic() > deadline:
                break
            publisher.ForcedPublish(publisher_context)
        return self._answered

    def read_bus(self, *, answering_at_most: int | None = None):
        """Delivers what has arrived on the bus to Drake's subscriber (its Diagram's step) and
        sets the newest message on the station's ``command_message`` input; with
        ``answering_at_most``, not a command answering the status after it, the one just
        published: that one waits, in arrival order with what came after it, for its own
        cycle's read (one step of delay, whatever the timing; the subscriber itself keeps
        only the newest message, so a quick controller's next answer would replace it).
        Over UDP, the counting bus (``count_bus``, on the same group) is read first: when it
        saw no command since the last read, the subscriber's step is skipped (it would find
        nothing: a packet reaches both sockets in one send), which saves ~60 us a cycle."""
        new = True
        if self._count_bus is not None:
            self._count_bus.handle(0)
            new = self._commands != self._commands_read
            self._commands_read = self._commands
        if new:
            self._receiver_time += 1e-6  # any later time: a step pumps the bus once or more
            self._receiver.AdvanceTo(self._receiver_time)
            received = self._newest.Eval(self._receiver_context)
            if received.serial != self._seen_serial:
                self._seen_serial = received.serial
                self._waiting.append(received)
        chosen = -1
        for i, received in enumerate(self._waiting):
            if answering_at_most is not None and received.command is not None and \
                    received.command.status_sequence == answering_at_most + 1:
                break  # an answer to a status not yet due: it and what came after wait
            chosen = i
        if chosen < 0:
            return
        received = self._waiting[chosen]
        del self._waiting[:chosen + 1]
        self._command.GetMutableData().set_value(received)

    def cycle(self, k: int) -> bool:
        """Cycle ``k`` (from 1): steps from t_(k-1) to t_k with the command read at the end of
        the cycle before, publishes status k, then reads the bus (the answers to status k-1,
        which had the whole period; an answer to status k, from a controller quicker than
        this read, waits for the next cycle: one step of delay, whatever the timing). False
        once the run has ended."""
        if not self.advance_to(k * self.hardware.scenario.time_step):
            return False
        self.read_bus(answering_at_most=k - 1)
        self.log()
        return True

    def log(self):
        """Samples the loggers (after the bus is read: a sample at t_k shows the command the
        step from t_k applies, and the gate's decision with it)."""
        for logger, context in self._loggers:
            logger.ForcedPublish(context)

    def advance_to(self, t: float) -> bool:
        """Steps to ``t``; False once the run has ended (diverged or stopped)."""
        if self.failure is not None or self.stop_reason:
            return False
        start = time.perf_counter()
        try:
            status = self.simulator.AdvanceTo(t)
        except DivergenceError as error:
            self.failure = error
            self.stop_reason = f"diverged: {error}"
            return False
        finally:
            self.wall_time_s += time.perf_counter() - start
        if status.reason() == status.ReturnReason.kReachedTerminationCondition:
            self.stop_reason = "a stop command"
            return False
        return True

    def run_realtime(self, duration: float, *, busy_wait: bool = False,
                     on_step: Callable[["StationRun"], bool] | None = None):
        """Runs to ``duration`` paced at real time, ending early on a stop command or a
        divergence: cycle k (``cycle``) starts at wall time t_(k-1), steps to t_k, publishes
        status k and reads the answers to status k-1 (which had the whole period); just before
        the step, a last read takes an answer to status k-2 that came late. A cycle
        starts at least ``ANSWER_WINDOW`` periods after the status before it (after a late
        cycle the station's time slips, a missed cycle, rather than run the next one before
        its controller could answer). It sleeps until
        ``SPIN_BEFORE_DEADLINE`` before a cycle is due and spins the rest; ``busy_wait``: spin
        through the whole wait (a CPU of its own; see scripts/realtime_benchmark.py).
        ``on_step(run)`` after each cycle (outside Drake's per-step events, which the
        station's message steps multiply): False ends the run."""
        h = self.hardware.scenario.time_step
        clock = self.hardware.clock or RealtimeClock()
        clock.start()
        sleep, now = time.sleep, time.perf_counter
        published = -np.inf
        steps = int(round(duration / h))
        self.cycle_s = cycle_s = np.full(steps, np.nan)
        # What each step applies, read as it starts (after the last look): the logs sample
        # after a cycle's read, before the last look can take a late answer.
        self.applied_at_step = applied = np.full(steps, np.nan)
        gate = self.hardware.gate
        gate_context = gate.GetMyContextFromRoot(self.context)
        link_status = gate.link_status_output
        applied_index = LINK_STATUS.index("applied_sequence")
        for k in range(1, steps + 1):
            deadline = clock.wall_of(k - 1, h)
            earliest = published + ANSWER_WINDOW * h
            if deadline < earliest:  # a late cycle (the OS, a slow step): the station's time
                clock.slip(earliest - deadline)  # slips rather than outrun its controller
                deadline = earliest
            left = deadline - now()
            if not busy_wait and left > SPIN_BEFORE_DEADLINE:
                sleep(left - SPIN_BEFORE_DEADLINE)
            while now() < deadline:
                pass
            # A last look for a late answer to status k-2 before the step that applies it.
            started = now()
            self.read_bus(answering_at_most=k - 2)
            self._count()
            applied[k - 1] = link_status.Eval(gate_context)[applied_index]
            if not self.cycle(k):
                break
            published = now()
            cycle_s[k - 1] = published - started
            if on_step is not None and not on_step(self):
                break

    def watch_for_stop(self):
        """Ends ``advance_to`` at the step a ``stop`` command arrives (a Simulator monitor)."""
        gate = self.hardware.gate
        gate_context = gate.GetMyContextFromRoot(self.context)
        stop = LINK_STATUS.index("stop")

        def monitor(root_context):
            if gate.link_status_output.Eval(gate_context)[stop]:
                return EventStatus.ReachedTermination(gate, "stop commanded")
            return EventStatus.DidNothing()

        self.simulator.set_monitor(monitor)

    def publish_last_status(self):
        """The last status: the current one with ``FAULT_STOPPING`` (a controller ends on it)."""
        sender = self.hardware.sender
        message = lcmt_gsp_status.decode(
            sender.status_message_output.Eval(sender.GetMyContextFromRoot(self.context)))
        message.fault_bits |= lcmt_gsp_status.FAULT_STOPPING
        self.hardware.lcm.Publish(STATUS_CHANNEL, message.encode())

    def finish(self) -> tuple[Run, Timing]:
        """The run (signals up to where it stopped, status ok or diverged) and its timing."""
        self.simulator.clear_monitor()
        self.publish_last_status()
        signals = collect_signals(self.hardware, self.context)
        run = Run(loop=self.hardware, signals=signals, wall_time_s=self.wall_time_s,
                  status="ok" if self.failure is None else "diverged", failure=self.failure)
        return run, self.timing(signals)

    def timing(self, signals) -> Timing:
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
        h = self.hardware.scenario.time_step
        cycle = np.rint(signals["time"] / h).astype(np.int64)
        started = np.flatnonzero(applied >= 0)
        counts = self.hardware.gate.counts(self.hardware.gate.GetMyContextFromRoot(self.context))
        clock = self.hardware.clock
        self._count()
        notes = {"commands_received": self._commands,
                 "commands_refused_on_bus": dict(sorted(self._refused.items())),
                 "station_missed_realtime_cycles":
                     int(clock.missed(-np.inf, -1)) if clock else 0,
                 **counts, "stop_reason": self.stop_reason or "duration reached"}
        cycle_s = self.cycle_s[np.isfinite(self.cycle_s)]
        if cycle_s.size:  # the wall time of each paced cycle: last look, step, publish, read
            notes.update({f"station_cycle_{name}_s": float(value) for name, value in (
                ("p50", np.percentile(cycle_s, 50)), ("p99", np.percentile(cycle_s, 99)),
                ("max", cycle_s.max()))})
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
