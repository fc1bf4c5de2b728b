"""``gsp-drake control``: the controller stack alone (desired trajectory, FK estimator, model,
controller), stepped by each ``lcmt_gsp_status`` it receives and answering it with an
``lcmt_gsp_command`` (Drake's LcmDrivenLoop pattern: the time is the status's).

Per status k (station time t_k = k h): the stack's inputs are set to its readings; the
stack's own updates of t_(k-1) run (its discrete state: integrators, the FK warm start),
which in the direct closed loop read the legs of t_k too (there Drake steps the plant, an
unrestricted update, before the discrete updates of the same time); Drake's Simulator
advances the stack to t_k; the command is evaluated and published. A repeated status is
answered again with the same command; an older one, a malformed one or one of another type
is counted and not stepped on. Statuses that arrive late (more than ``status_expire`` after
the one before it) or are missing (a gap in the sequence numbers) are counted;
``status_fault_limit`` of them in a row, or no status for ``status_timeout``, make the
controller send ``hold`` and stop with a reason.

It trusts only its station: a status must carry the key's tag (``hardware.auth``) and the
session it joined (its first valid status's), and come after the last one it answered; one
further ahead than the time since then allows (one sequence in lockstep) is refused and
counted, as is one of another session or with a wrong tag. ``FAULT_STOPPING`` ends it only
from such a status. Its commands carry the session, its own random ``controller_id`` and
the tag.
"""

import dataclasses
import time
from typing import Any

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from gsp_drake.control.base import LegController
from gsp_drake.errors import ControllerFailure
from gsp_drake.geometry import GspGeometry
from gsp_drake.hardware.bus import Bus
from gsp_drake.hardware.messages import (
    COMMAND_CHANNEL,
    MODE_HOLD,
    MODE_RUN,
    STATUS_CHANNEL,
    decode_status,
    encode_command,
    new_identity,
    utime_of,
)
from gsp_drake.hardware.timing import Timing, timing_from
from gsp_drake.lcmtypes import lcmt_gsp_status
from gsp_drake.metrics import tracking_metrics
from gsp_drake.simulation.scenarios import ScenarioConfig, desired_samples, run_steps
from gsp_drake.stack.controller_stack import add_controller_stack


class _Settable:
    """A fixed input's value, set in place: ``GetMutableData`` marks what depends on it out of
    date, and the values go straight into the vector's memory (a new FixValue per status
    costs twice as much; a ``set_value`` through the BasicVector, a third more)."""

    def __init__(self, fixed: Any) -> None:
        self._fixed = fixed
        self._values = fixed.GetMutableData().get_mutable_value().get_mutable_value()

    def set_value(self, values: np.ndarray | list[float]) -> None:
        self._fixed.GetMutableData()
        self._values[:] = values


class LinkLostError(Exception):
    """The controller stopped: the link to its station broke (one line: why)."""


class ControllerStoppedError(LinkLostError):
    """The controller's own code failed (``failure``, a ``ControllerFailure``): hold was
    sent."""

    def __init__(self, failure: ControllerFailure) -> None:
        super().__init__(f"{failure}: sent hold")
        self.failure = failure


@dataclasses.dataclass
class ControllerRecord:
    """What the controller saw and did, one row per answered status."""

    time: np.ndarray
    sequence: np.ndarray
    leg_lengths: np.ndarray
    leg_velocities: np.ndarray
    leg_forces: np.ndarray
    desired_leg_lengths: np.ndarray
    latency_s: np.ndarray  # from the status received to its command published
    compute_s: np.ndarray  # of which the stack's step (decode, step, encode, publish)
    fault_bits: np.ndarray


class ControllerNode:
    """The controller stack of ``scenario`` with ``controller`` on the bus ``lcm``.
    ``handle(data, received)`` answers one status (bytes, the wall time it arrived);
    ``poll(timeout_ms)`` delivers and answers what has arrived. ``realtime``: statuses come
    paced at real time, so one that arrives late is counted (stepped in lockstep, none is)."""

    def __init__(self, scenario: ScenarioConfig, controller: LegController, *, lcm: Bus,
                 controller_name: str = "", realtime: bool = True, key: bytes | None = None,
                 controller_id: int | None = None) -> None:
        self.scenario = scenario
        self.key = key
        self.controller_id = new_identity() if controller_id is None else int(controller_id)
        self.session: int | None = None  # joined at the first valid status
        self._realtime = realtime
        self.controller_name = controller_name or type(controller).__name__
        self.lcm = lcm
        self.period = scenario.time_step
        geometry = scenario.load_geometry()
        self.desired = desired_samples(scenario, geometry)
        builder = DiagramBuilder()
        self.stack = add_controller_stack(builder, scenario.stack_config(), controller,
                                          geometry=geometry, desired=self.desired,
                                          with_estimator=controller.uses_model)
        for name in ("leg_lengths", "leg_velocities"):
            builder.ExportInput(self.stack.port(name), name)
        builder.ExportOutput(self.stack.port("leg_force_command"), "leg_force_command")
        self.diagram = builder.Build()
        self.diagram.set_name(f"controller_node_{scenario.name}")
        self.context = self.diagram.CreateDefaultContext()
        self.simulator = Simulator(self.diagram, self.context)
        self._lengths = self.diagram.GetInputPort("leg_lengths")
        self._velocities = self.diagram.GetInputPort("leg_velocities")
        self._forces = self.diagram.GetOutputPort("leg_force_command")
        self._warm_up(geometry)
        self._fixed_lengths = _Settable(self._lengths.FixValue(self.context, np.zeros(6)))
        self._fixed_velocities = _Settable(self._velocities.FixValue(self.context, np.zeros(6)))
        self._inbox: list[tuple[bytes, float]] = []
        lcm.subscribe(STATUS_CHANNEL, self._on_status)
        link = scenario.hardware
        self._expire = link.status_expire if realtime else np.inf
        self._fault_limit = link.status_fault_limit
        capacity = run_steps(scenario) + 2
        self._rows = 0
        self.record = ControllerRecord(
            time=np.zeros(capacity), sequence=np.zeros(capacity, dtype=np.int64),
            leg_lengths=np.zeros((capacity, 6)), leg_velocities=np.zeros((capacity, 6)),
            leg_forces=np.zeros((capacity, 6)), desired_leg_lengths=np.zeros((capacity, 6)),
            latency_s=np.zeros(capacity), compute_s=np.zeros(capacity),
            fault_bits=np.zeros(capacity, dtype=np.int64))
        self.last_sequence = -1
        self._last_command = b""
        self._previous_arrival = 0.0
        self._first_utime = None
        self.counts = {"received": 0, "repeated": 0, "older": 0, "refused": 0, "late": 0,
                       "missed": 0, "refused_unauthenticated": 0, "refused_session": 0,
                       "refused_ahead": 0}
        self._faults_in_row = 0
        self.station_stopping = False
        self.last_received: float | None = None

    def _warm_up(self, geometry: GspGeometry, steps: int = 50) -> None:
        """Runs the stack for ``steps`` steps at home in a Context of its own, so that the
        first status is not answered late by first calls (compiled kernels loaded, caches
        allocated)."""
        context = self.diagram.CreateDefaultContext()
        self._lengths.FixValue(context, geometry.home_leg_lengths - geometry.leg_reading_offsets)
        self._velocities.FixValue(context, np.zeros(6))
        simulator = Simulator(self.diagram, context)
        simulator.Initialize()
        for k in range(1, steps + 1):
            simulator.AdvanceTo(k * self.period)
            self._forces.Eval(context)
        encode_command(utime=0, status_sequence=0, leg_forces=np.zeros(6))

    def _on_status(self, data: bytes) -> None:
        self._inbox.append((data, time.perf_counter()))

    def poll(self, timeout_ms: int = 0) -> int:
        """Delivers what has arrived (waiting up to ``timeout_ms``) and answers each status;
        the number answered. Raises ``LinkLostError`` past the fault limit (``hold`` sent)."""
        self.lcm.handle(timeout_ms)
        answered = 0
        while self._inbox:
            data, received = self._inbox.pop(0)
            answered += self.handle(data, received)
        return answered

    def handle(self, data: bytes, received: float) -> int:
        """Answers the status ``data`` that arrived at ``received`` (``time.perf_counter``);
        1 if it stepped on it, else 0."""
        start = time.perf_counter()
        self.counts["received"] += 1
        status, why = decode_status(data, self.key)
        if status is None:  # not the station's (no station sends these): counted, ignored
            self.counts["refused_unauthenticated" if why == "unauthenticated" else
                        "refused"] += 1
            return 0
        if not self._admitted(status, received):
            return 0
        k = int(status.sequence)
        self.last_received = received
        if status.fault_bits & lcmt_gsp_status.FAULT_STOPPING:
            self.station_stopping = True
            return 0
        if k >= len(self.record.time) - 1:
            raise LinkLostError(f"a status at t = {k * self.period:.3f} s, past the scenario's "
                                f"{self.scenario.duration:g} s (give both programs the same "
                                "`duration`)")
        faulty = self._late_or_missing(k, received)
        t = k * self.period  # the station's periodic time, exactly as Drake computes it
        forces = self._step(t, status)
        assert self.session is not None  # joined by _admitted
        command = encode_command(utime=status.utime, status_sequence=k, leg_forces=forces,
                                 mode=MODE_RUN, session=self.session,
                                 controller_id=self.controller_id, key=self.key)
        self.lcm.publish(COMMAND_CHANNEL, command)
        published = time.perf_counter()
        self._last_command = command
        self.last_sequence = k
        self._store(t, k, status, forces, published - received, published - start)
        if faulty:
            self._fault("late or missing statuses")
        else:
            self._faults_in_row = 0
        return 1

    def _admitted(self, status: lcmt_gsp_status, received: float) -> bool:
        """Whether ``handle`` steps on an authenticated status: of the joined session (the
        first status joins it), newer than the last one answered (a repeat is answered again
        with the same command), and not further ahead than the time since then allows; what
        is not is counted."""
        if self.session is None:
            self.session = status.session  # the station's session: joined
        elif status.session != self.session:
            self.counts["refused_session"] += 1  # another station's, or forged: ignored
            return False
        k = int(status.sequence)
        if k == self.last_sequence:  # the station's start: status 0 again until answered
            self.counts["repeated"] += 1
            self.last_received = received
            if self._last_command:
                self.lcm.publish(COMMAND_CHANNEL, self._last_command)
            return False
        if k < self.last_sequence:
            self.counts["older"] += 1
            return False
        if self.last_sequence >= 0:
            # Lost statuses (UDP) leave a gap the time since the last one explains; one
            # further ahead is not the station's (or not yet due): refused, counted.
            allowed = 1
            if self._realtime:
                allowed = max(1, int(round((received - self._previous_arrival) /
                                           self.period)) + 1)
            if k - self.last_sequence > allowed:
                self.counts["refused_ahead"] += 1
                return False
        return True

    def _late_or_missing(self, k: int, received: float) -> bool:
        """Whether status ``k`` came late or after a gap (each counted); notes its arrival."""
        # Late: more than status_expire after the status before it (the link stalled; the
        # two programs' clocks need not agree). Missing: a gap in the sequence numbers.
        faulty = False
        if self.last_sequence >= 0 and k > self.last_sequence + 1:
            self.counts["missed"] += k - self.last_sequence - 1
            faulty = True
        if self.last_sequence > 0 and received - self._previous_arrival > self._expire:
            self.counts["late"] += 1
            faulty = True
        self._previous_arrival = received
        return faulty

    def _step(self, t: float, status: lcmt_gsp_status) -> np.ndarray:
        """The stack stepped to ``t`` on the status's legs; its leg force command. A
        controller's failure sends hold and raises ``ControllerStoppedError``."""
        context = self.context
        self._fixed_lengths.set_value(status.leg_lengths)
        self._fixed_velocities.set_value(status.leg_velocities)
        try:
            if self.last_sequence < 0:
                context.SetTime(t)
                self.simulator.Initialize()
            else:
                # AdvanceTo first runs the events pending at the previous status's time (the
                # stack's own updates), which read these legs, as in the direct loop (where
                # the plant steps first); then it moves on to this status's time.
                self.simulator.AdvanceTo(t)
            forces = self._forces.Eval(context)
        except ControllerFailure as failure:
            self.send_hold()
            raise ControllerStoppedError(failure) from None
        return forces

    def _store(self, t: float, k: int, status: lcmt_gsp_status, forces: np.ndarray,
               latency: float, compute: float) -> None:
        r, n = self.record, self._rows
        r.time[n], r.sequence[n], r.latency_s[n], r.compute_s[n] = t, k, latency, compute
        r.leg_lengths[n] = status.leg_lengths
        r.leg_velocities[n] = status.leg_velocities
        r.leg_forces[n] = forces
        r.desired_leg_lengths[n] = self.desired.desired_leg_lengths[k]
        r.fault_bits[n] = status.fault_bits
        self._rows = n + 1

    def _fault(self, what: str) -> None:
        self._faults_in_row += 1
        if self._faults_in_row >= self._fault_limit:
            self.send_hold()
            raise LinkLostError(f"{self._faults_in_row} {what} in a row (status_fault_limit "
                           f"{self._fault_limit}): sent hold")

    def send_hold(self) -> None:
        """Asks the station to hold the platform (answering the last status answered; the
        hold also releases the session). Nothing to send before a status was answered."""
        if self.session is None or self.last_sequence < 0:
            return
        k = self.last_sequence
        self.lcm.publish(COMMAND_CHANNEL, self.command(k, np.zeros(6), MODE_HOLD))

    def command(self, k: int, forces: np.ndarray, mode: int) -> bytes:
        """A command of this controller answering status ``k`` (signed)."""
        return encode_command(utime=utime_of(k, self.period), status_sequence=k,
                              leg_forces=forces, mode=mode, session=self.session or 0,
                              controller_id=self.controller_id, key=self.key)

    def rows(self) -> ControllerRecord:
        """The record up to the last answered status (views)."""
        n = self._rows
        return ControllerRecord(**{f.name: getattr(self.record, f.name)[:n]
                                   for f in dataclasses.fields(ControllerRecord)})

    def timing(self) -> Timing:
        """Latency from a status received to its command published; cycles: the station cycles
        from the first answered status to the last; missed: statuses never received."""
        rows = self.rows()
        cycles = int(rows.sequence[-1] - rows.sequence[0] + 1) if len(rows.sequence) else 0
        notes: dict[str, Any] = {f"statuses_{key}": value for key, value in self.counts.items()}
        notes["controller_id"] = f"{self.controller_id & (2 ** 64 - 1):016x}"
        notes["authenticated"] = self.key is not None
        if len(rows.compute_s):
            notes.update(compute_p50_s=float(np.percentile(rows.compute_s, 50)),
                         compute_p99_s=float(np.percentile(rows.compute_s, 99)))
        return timing_from(rows.latency_s, period=self.period, cycles=cycles,
                           missed=self.counts["missed"], notes=notes)

    def metrics(self) -> dict:
        """Tracking as the controller saw it (its encoder readings against its desired
        lengths), with its counts."""
        rows = self.rows()
        data = {"status": "ok", "controller": self.controller_name,
                "scenario": self.scenario.name, "answered": len(rows.time),
                "refused_unauthenticated": self.counts["refused_unauthenticated"]}
        if len(rows.time) > 1:
            data.update(tracking_metrics(rows.time, rows.leg_lengths - rows.desired_leg_lengths,
                                         rows.leg_forces, self.period,
                                         final_window=min(1.0, rows.time[-1] - rows.time[0])))
        return data
