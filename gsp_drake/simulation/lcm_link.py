"""The station's side of the LCM link: what a platform's driver does with the messages
``lcmt_gsp_command`` (in) and ``lcmt_gsp_status`` (out), as Drake systems.

    LcmSubscriberSystem(GSP_COMMAND, CommandSerializer) --> CommandGate --> leg_force_command
    station outputs + CommandGate.link_status --> StatusSender --> LcmPublisherSystem(GSP_STATUS)

A command is checked where it is decoded (``decode_command``): a message that is not a whole
``lcmt_gsp_command`` (cut, padded, another type on the channel), a non-finite force or an
unknown mode is counted and never applied. The gate then applies the newest command if it is
not older than the last one applied (by the sequence number of the status it answers), does
not answer a status not yet sent, is younger than ``command_expire`` and asks to run; in every
other case the drives hold the platform where it is with their own position loop (a PID on
the leg lengths about the lengths when the hold began, its gains shaped by the platform's
leg-space inertia), and the status says why in its fault bits.
"""

import dataclasses
import math
import struct
import typing

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, LeafSystem, ValueProducer
from pydrake.systems.lcm import SerializerInterface

from gsp_drake.lcmtypes import lcmt_gsp_command, lcmt_gsp_status

STATUS_CHANNEL = "GSP_STATUS"
COMMAND_CHANNEL = "GSP_COMMAND"
MODE_RUN = lcmt_gsp_command.MODE_RUN
MODE_HOLD = lcmt_gsp_command.MODE_HOLD
MODE_STOP = lcmt_gsp_command.MODE_STOP
MODES = {MODE_RUN: "run", MODE_HOLD: "hold", MODE_STOP: "stop"}
FAULT_BITS = {name: getattr(lcmt_gsp_status, name) for name in dir(lcmt_gsp_status)
              if name.startswith("FAULT_")}
_COMMAND_FINGERPRINT = lcmt_gsp_command._get_packed_fingerprint()
_STATUS_FINGERPRINT = lcmt_gsp_status._get_packed_fingerprint()
# The messages' wire layout (big-endian, as lcm-gen's encoders; tests/test_lcm_messages.py
# checks these against them): packed directly, ~3 us where the generated classes take ~25.
_COMMAND_LAYOUT = struct.Struct(">qq6db")
_STATUS_LAYOUT = struct.Struct(">qq6d6d6diqq")
_COMMAND_SIZE = len(lcmt_gsp_command().encode())
_STATUS_SIZE = len(lcmt_gsp_status().encode())
# link_status: what the gate decided at a step, logged and read by the status.
LINK_STATUS = ("fault_bits", "applied_sequence", "command_age_s", "holding", "stop",
               "refused_total", "refused_malformed", "refused_nonfinite", "refused_stale")


def fault_names(bits: int) -> list[str]:
    """The names of the fault bits set in ``bits`` (``FAULT_HOLD`` ...)."""
    return [name for name, bit in sorted(FAULT_BITS.items(), key=lambda kv: kv[1])
            if int(bits) & bit]


@dataclasses.dataclass(frozen=True)
class Command:
    """A decoded command whose forces are finite and whose mode is known."""

    utime: int
    status_sequence: int
    leg_forces: np.ndarray  # read-only
    mode: int


@dataclasses.dataclass(frozen=True)
class Received:
    """The newest message on the command channel as the subscriber holds it: its ``serial``
    (messages decoded so far; 0: none yet), the command, or None and why it was refused."""

    serial: int = 0
    command: Command | None = None
    refused: str = ""

    def __deepcopy__(self, memo):  # immutable: Drake copies abstract values every step
        return self

    def __copy__(self):
        return self


def decode_command(data: bytes) -> tuple[Command | None, str]:
    """(the command, "") or (None, why): "another type" (not this type's fingerprint),
    "malformed" (cut or padded), "non-finite forces", "unknown mode"."""
    data = bytes(data)
    if data[:8] != _COMMAND_FINGERPRINT:
        return None, "another type"
    if len(data) != _COMMAND_SIZE:
        return None, "malformed"
    utime, sequence, *forces, mode = _COMMAND_LAYOUT.unpack_from(data, 8)
    if not all(map(math.isfinite, forces)):
        return None, "non-finite forces"
    if mode not in MODES:
        return None, "unknown mode"
    forces = np.array(forces)
    forces.flags.writeable = False
    return Command(utime, sequence, forces, mode), ""




def encode_command(*, utime: int, status_sequence: int, leg_forces, mode: int = MODE_RUN
                   ) -> bytes:
    """An ``lcmt_gsp_command`` as bytes; ValueError for non-finite forces or a bad mode (a
    controller never sends what the station would refuse)."""
    forces = np.asarray(leg_forces, dtype=float).ravel().tolist()
    if len(forces) != 6 or not all(map(math.isfinite, forces)):
        raise ValueError(f"leg_forces must be six finite numbers, got {forces}")
    if mode not in MODES:
        raise ValueError(f"mode must be one of {sorted(MODES)}, got {mode!r}")
    return _COMMAND_FINGERPRINT + _COMMAND_LAYOUT.pack(int(utime), int(status_sequence),
                                                       *forces, int(mode))


class Status(typing.NamedTuple):
    """A decoded ``lcmt_gsp_status`` (the same fields; readings as tuples). A named tuple: a
    controller decodes one per status, and a frozen dataclass takes twice as long to make."""

    utime: int
    sequence: int
    leg_lengths: tuple
    leg_velocities: tuple
    drive_currents: tuple
    fault_bits: int
    cycle_count: int
    missed_cycles: int


def decode_status(data: bytes) -> tuple[Status | None, str]:
    """(the status, "") or (None, why), as ``decode_command``; non-finite leg readings are
    "non-finite readings" (a controller never steps on them)."""
    data = bytes(data)
    if data[:8] != _STATUS_FINGERPRINT:
        return None, "another type"
    if len(data) != _STATUS_SIZE:
        return None, "malformed"
    v = _STATUS_LAYOUT.unpack_from(data, 8)
    readings = v[2:14]
    if not all(map(math.isfinite, readings)):
        return None, "non-finite readings"
    return Status(v[0], v[1], v[2:8], v[8:14], v[14:20], v[20], v[21], v[22]), ""


class CommandSerializer(SerializerInterface):
    """Drake's LcmSubscriberSystem serializer for ``lcmt_gsp_command`` that never raises: each
    message becomes a ``Received`` (the checked command or why it was refused)."""

    def __init__(self):
        SerializerInterface.__init__(self)
        self._serial = 0

    def CreateDefaultValue(self):
        return AbstractValue.Make(Received())

    def Deserialize(self, buffer, abstract_value):
        self._serial += 1
        command, why = decode_command(buffer)
        abstract_value.set_value(Received(self._serial, command, why))

    def Serialize(self, abstract_value):
        received = abstract_value.get_value()
        if received.command is None:
            raise ValueError("cannot serialize a refused command")
        c = received.command
        return encode_command(utime=c.utime, status_sequence=c.status_sequence,
                              leg_forces=c.leg_forces, mode=c.mode)


class EncodedSerializer(SerializerInterface):
    """Drake's LcmPublisherSystem serializer for a message already encoded (``bytes`` on the
    input port): Drake copies an abstract input every step, and a Python message object's copy
    costs ~70 us where bytes cost nothing."""

    def __init__(self):
        SerializerInterface.__init__(self)

    def CreateDefaultValue(self):
        return AbstractValue.Make(b"")

    def Deserialize(self, buffer, abstract_value):
        abstract_value.set_value(bytes(buffer))

    def Serialize(self, abstract_value):
        return abstract_value.get_value()


# CommandGate's discrete state, by name (one vector).
_STATE = ["last_serial", "applied_sequence", "has_command", "sequence", "utime_s", "mode",
          *[f"force_{i}" for i in range(6)], "holding", *[f"hold_length_{i}" for i in range(6)],
          *[f"hold_force_{i}" for i in range(6)], *[f"last_force_{i}" for i in range(6)],
          "refused_malformed", "refused_nonfinite", "refused_stale", "expired_cycles",
          "hold_cycles"]
_S = {name: k for k, name in enumerate(_STATE)}
_FORCE = slice(_S["force_0"], _S["force_0"] + 6)
_HOLD_LENGTH = slice(_S["hold_length_0"], _S["hold_length_0"] + 6)
_HOLD_FORCE = slice(_S["hold_force_0"], _S["hold_force_0"] + 6)
_LAST_FORCE = slice(_S["last_force_0"], _S["last_force_0"] + 6)


class CommandGate(LeafSystem):
    """Applies the newest valid command or holds the platform (see the module's docstring).

    .. pydrake_system::

        name: CommandGate
        input_ports:
        - command_message
        - leg_lengths
        - leg_velocities
        output_ports:
        - leg_force_command
        - link_status

    ``command_message``: the subscriber's ``Received``; ``leg_lengths``, ``leg_velocities``:
    the drives' own encoders (the station's). ``link_status``: ``LINK_STATUS`` (the fault
    bits, the applied command's status sequence or -1 while holding, its age (s, -1 without
    one), holding, stop requested, and the refusal counts). Its state advances every
    ``period``; outputs follow the newest message at once (no extra step of delay).
    """

    def __init__(self, *, period: float, command_expire: float, hold_inertia: np.ndarray,
                 hold_frequency: float, hold_damping_ratio: float = 1.0,
                 hold_integral: float = 0.0):
        super().__init__()
        self._period = float(period)
        self._expire = float(command_expire)
        inertia = np.array(hold_inertia, dtype=float)
        if inertia.shape != (6, 6) or not np.all(np.isfinite(inertia)) or \
                not np.allclose(inertia, inertia.T) or np.linalg.eigvalsh(inertia).min() <= 0:
            raise ValueError("hold_inertia must be a symmetric positive definite (6, 6) "
                             f"matrix, got {np.array2string(inertia, threshold=40)}")
        for name, value in (("hold_frequency", hold_frequency),
                            ("hold_damping_ratio", hold_damping_ratio),
                            ("hold_integral", hold_integral)):
            if not np.isfinite(value) or value < 0:
                raise ValueError(f"{name} must be finite and >= 0, got {value!r}")
        omega = float(hold_frequency)
        # Per mode of the inertia: s^2 + 2 zeta w s + w^2 (plus the integral at w_i).
        self._K = inertia * omega ** 2  # N/m
        self._D = inertia * (2.0 * float(hold_damping_ratio) * omega)  # N s/m
        self._Ki = self._K * float(hold_integral)  # N/(m s)
        self.command_message_input = self.DeclareAbstractInputPort(
            "command_message", AbstractValue.Make(Received()))
        self.leg_lengths_input = self.DeclareVectorInputPort("leg_lengths", 6)
        self.leg_velocities_input = self.DeclareVectorInputPort("leg_velocities", 6)
        initial = np.zeros(len(_STATE))
        initial[_S["applied_sequence"]] = -1.0
        self._state = self.DeclareDiscreteState(initial)
        # The decision reads the time, the state and the message, not the legs: the plant's
        # step (which changes the legs) does not make it compute again.
        self._decision = self.DeclareCacheEntry(
            "decision", ValueProducer(allocate=AbstractValue.Make(()).Clone,
                                      calc=self._calc_decision),
            {self.time_ticket(), self.xd_ticket(), self.all_parameters_ticket(),
             self.input_port_ticket(self.command_message_input.get_index())})
        self.leg_force_command_output = self.DeclareVectorOutputPort(
            "leg_force_command", 6, self._calc_force)
        self.link_status_output = self.DeclareVectorOutputPort(
            "link_status", len(LINK_STATUS), self._calc_link_status)
        self.DeclarePeriodicDiscreteUpdateEvent(self._period, 0.0, self._update)

    def _calc_decision(self, context, value):
        value.set_value(self._decide(context))

    def _decide(self, context):
        """(the command's forces or None to hold, link_status, new state) at the context's
        time. The hold's lengths are latched by the update (``_update``)."""
        x = context.get_discrete_state(self._state).get_value()
        new = x.copy()
        received = self.command_message_input.Eval(context)
        t = context.get_time()
        cycle = int(round(t / self._period))
        if received.serial != x[_S["last_serial"]]:
            new[_S["last_serial"]] = received.serial
            command = received.command
            if command is None:
                key = "refused_nonfinite" if received.refused == "non-finite forces" \
                    else "refused_malformed"
                new[_S[key]] += 1
            elif command.status_sequence < x[_S["applied_sequence"]] or \
                    command.status_sequence > cycle:
                new[_S["refused_stale"]] += 1  # older than the last applied, or not yet sent
            else:
                new[_S["has_command"]] = 1.0
                new[_S["sequence"]] = command.status_sequence
                new[_S["utime_s"]] = command.utime * 1e-6
                new[_S["mode"]] = command.mode
                new[_FORCE] = command.leg_forces
        bits = 0
        age = t - new[_S["utime_s"]] if new[_S["has_command"]] else -1.0
        mode = int(new[_S["mode"]])
        stop = 0.0
        if not new[_S["has_command"]]:
            bits |= lcmt_gsp_status.FAULT_NO_COMMAND
        elif mode == MODE_STOP:
            bits |= lcmt_gsp_status.FAULT_STOPPING
            stop = 1.0
        elif mode == MODE_HOLD:
            bits |= lcmt_gsp_status.FAULT_HOLD_COMMANDED
        elif age > self._expire * (1 + 1e-9):
            bits |= lcmt_gsp_status.FAULT_COMMAND_EXPIRED
            new[_S["expired_cycles"]] += 1
        if received.serial and received.command is None or \
                new[_S["refused_stale"]] > x[_S["refused_stale"]]:
            bits |= lcmt_gsp_status.FAULT_COMMAND_REFUSED
        if bits & ~lcmt_gsp_status.FAULT_COMMAND_REFUSED:  # anything but a refusal: hold
            bits |= lcmt_gsp_status.FAULT_HOLD
            force = None
            new[_S["hold_cycles"]] += 1
            if not x[_S["holding"]]:  # the hold begins: its integral from zero
                new[_S["holding"]] = 1.0
                new[_HOLD_FORCE] = 0.0
            applied = -1.0
        else:
            new[_S["holding"]] = 0.0
            force = new[_FORCE].copy()
            new[_S["applied_sequence"]] = new[_S["sequence"]]
            new[_LAST_FORCE] = force
            applied = new[_S["sequence"]]
        refused = new[_S["refused_malformed"]] + new[_S["refused_nonfinite"]] + \
            new[_S["refused_stale"]]
        status = np.array([bits, applied, age, new[_S["holding"]], stop, refused,
                           new[_S["refused_malformed"]], new[_S["refused_nonfinite"]],
                           new[_S["refused_stale"]]])
        return force, status, new

    def _calc_force(self, context, output: BasicVector):
        """The command's forces, or the drives' position loop: a PID on the leg lengths about
        the lengths latched when the hold began (the lengths now, at its first step), its
        gains the leg-space inertia A times w^2 (stiffness), 2 zeta w (damping) and w^2 w_i
        (the integral, which finds the platform's static load), so that every mode of the
        platform, light or heavy, brakes as s^2 + 2 zeta w s + w^2. A leg with no reading
        (NaN) gets no correction from it."""
        force, _, new = self._decision.Eval(context)
        if force is not None:
            output.SetFromVector(force)
            return
        r = self.leg_lengths_input.Eval(context)
        v = self.leg_velocities_input.Eval(context)
        x = context.get_discrete_state(self._state).get_value()
        latched = x[_HOLD_LENGTH] if x[_S["holding"]] else r
        error = latched - r
        error[~np.isfinite(error)] = 0.0  # a leg with no reading gets no correction
        v = np.where(np.isfinite(v), v, 0.0)
        correction = self._K @ error - self._D @ v
        output.SetFromVector(new[_HOLD_FORCE] + correction)

    def _calc_link_status(self, context, output: BasicVector):
        output.SetFromVector(self._decision.Eval(context)[1])

    def _update(self, context, discrete_state):
        x = context.get_discrete_state(self._state).get_value()
        new = self._decision.Eval(context)[2]
        if new[_S["holding"]]:
            new = new.copy()  # the cached decision is not ours to change
            r = self.leg_lengths_input.Eval(context)
            if not x[_S["holding"]]:
                new[_HOLD_LENGTH] = r
            else:
                error = new[_HOLD_LENGTH] - r
                error[~np.isfinite(error)] = 0.0
                new[_HOLD_FORCE] += self._period * (self._Ki @ error)
        discrete_state.get_mutable_vector(self._state).SetFromVector(new)

    def counts(self, context) -> dict[str, int]:
        """The refusal and hold counts held in ``context`` (the gate's own Context)."""
        x = context.get_discrete_state(self._state).get_value()
        return {key: int(x[_S[key]]) for key in ("refused_malformed", "refused_nonfinite",
                                                 "refused_stale", "expired_cycles",
                                                 "hold_cycles")}


class RealtimeClock:
    """The wall clock of a paced station: a status published more than half a period after
    its own time is a missed cycle (the station ran behind real time). Outside any Context:
    wall time is not state."""

    def __init__(self):
        import time

        self._now = time.perf_counter
        self._start = None
        self._missed = 0
        self._last_cycle = -1
        self.slipped_s = 0.0

    def start(self):
        self._start = self._now()
        self._missed, self._last_cycle = 0, -1
        self.slipped_s = 0.0

    def wall_of(self, cycle: int, period: float) -> float:
        """The wall time (``time.perf_counter``) at which ``cycle`` is due."""
        return self._start + self.slipped_s + cycle * period

    def slip(self, seconds: float):
        """Lets the station's time fall ``seconds`` behind the wall clock for good."""
        self.slipped_s += seconds

    def missed(self, t: float, cycle: int, period: float = 0.0) -> int:
        """Missed cycles so far, counting ``cycle`` (at station time ``t``) once."""
        if self._start is not None and cycle > self._last_cycle:
            self._last_cycle = cycle
            if self._now() - self._start - self.slipped_s > t:
                self._missed += 1
        return self._missed


class StatusSender(LeafSystem):
    """The station's ``lcmt_gsp_status`` at each step, encoded (for ``EncodedSerializer``):
    the encoders, the drives' currents, the fault bits (the gate's, a current-limited drive, a
    loop gap over ``gap_limit``), the cycle count (time over ``period``) and the cycles a
    ``clock`` saw missed.

    .. pydrake_system::

        name: StatusSender
        input_ports:
        - leg_lengths
        - leg_velocities
        - drive_currents
        - station_status
        - link_status
        output_ports:
        - status_message
    """

    def __init__(self, *, period: float, gap_limit: float, clock: RealtimeClock | None = None):
        super().__init__()
        self._period = float(period)
        self._gap_limit = float(gap_limit)
        self._clock = clock
        self.leg_lengths_input = self.DeclareVectorInputPort("leg_lengths", 6)
        self.leg_velocities_input = self.DeclareVectorInputPort("leg_velocities", 6)
        self.drive_currents_input = self.DeclareVectorInputPort("drive_currents", 6)
        self.station_status_input = self.DeclareVectorInputPort("station_status", 12)
        self.link_status_input = self.DeclareVectorInputPort("link_status", len(LINK_STATUS))
        self.status_message_output = self.DeclareAbstractOutputPort(
            "status_message", lambda: AbstractValue.Make(b""), self._calc)

    def _calc(self, context, output):
        # Python floats throughout (tolist): numpy's per-element scalars cost more here.
        t = context.get_time()
        cycle = int(round(t / self._period))
        station = self.station_status_input.Eval(context).tolist()
        bits = int(self.link_status_input.Eval(context)[0])
        if max(station[6:]) > 0.5:
            bits |= lcmt_gsp_status.FAULT_CURRENT_LIMITED
        if max(station[:6]) > self._gap_limit:
            bits |= lcmt_gsp_status.FAULT_LOOP_GAP
        missed = self._clock.missed(t, cycle, self._period) if self._clock else 0
        output.set_value(_STATUS_FINGERPRINT + _STATUS_LAYOUT.pack(
            int(round(t * 1e6)), cycle, *self.leg_lengths_input.Eval(context).tolist(),
            *self.leg_velocities_input.Eval(context).tolist(),
            *self.drive_currents_input.Eval(context).tolist(), bits, cycle, missed))


def check_lcm_url(url: str, *, allow_network: bool = False) -> str:
    """``url`` if it keeps traffic on this host: ``memq://``, or ``udpm://`` with ``ttl=0``
    (LCM's default when no ttl is given). ValueError for another scheme, a malformed URL, or
    a ttl above 0 without ``allow_network`` (LCM is unauthenticated: anyone on the network
    could command the platform). Returns a warning line, or "" (the caller prints it)."""
    from urllib.parse import parse_qs, urlsplit

    if not isinstance(url, str) or "://" not in url:
        raise ValueError(f"lcm_url = {url!r}: must be memq:// or udpm://GROUP:PORT?ttl=0")
    parts = urlsplit(url)
    if parts.scheme == "memq":
        return ""
    if parts.scheme != "udpm":
        raise ValueError(f"lcm_url = {url!r}: the scheme must be udpm (multicast) or memq "
                         "(in-process)")
    try:
        port = parts.port
        ttl_values = parse_qs(parts.query, strict_parsing=bool(parts.query)).get("ttl", ["0"])
        ttl = int(ttl_values[-1])
    except ValueError as error:
        raise ValueError(f"lcm_url = {url!r}: {error}") from None
    if not parts.hostname or port is None:
        raise ValueError(f"lcm_url = {url!r}: needs a multicast group and a port, e.g. "
                         "udpm://239.255.76.67:7667?ttl=0")
    if ttl < 0 or ttl > 255:
        raise ValueError(f"lcm_url = {url!r}: ttl must be in [0, 255]")
    if ttl > 0:
        if not allow_network:
            raise ValueError(f"lcm_url = {url!r}: ttl={ttl} sends the platform's messages off "
                             "this host, and LCM is unauthenticated (anyone on the network "
                             "could command the platform): give --allow-network to mean it")
        return (f"warning: ttl={ttl}: status and commands leave this host unauthenticated; "
                "anyone on the network can read them and command the platform")
    return ""


class OneStepActuationDelay(LeafSystem):
    """The direct closed loop's model of the bus: the plant at t_k gets the command computed
    at t_(k-1), as the station does over LCM (the command answering status k reaches the
    drives at step k+1). It latches in an unrestricted update, as the discrete plant steps,
    so it reads the command of t_(k-1) before the plant's step changes the legs (a discrete
    ``ZeroOrderHold`` would latch after it, mixing in the legs of t_k). Starts at zero, as
    the station's hold at rest does.

    .. pydrake_system::

        name: OneStepActuationDelay
        input_ports:
        - leg_force_command
        output_ports:
        - delayed_leg_force_command
    """

    def __init__(self, period: float):
        super().__init__()
        self.DeclareVectorInputPort("leg_force_command", 6)
        self._state = self.DeclareDiscreteState(6)
        self.DeclareStateOutputPort("delayed_leg_force_command", self._state)
        self.DeclarePeriodicUnrestrictedUpdateEvent(float(period), 0.0, self._latch)

    def _latch(self, context, state):
        state.get_mutable_discrete_state(self._state).SetFromVector(
            self.get_input_port().Eval(context))


def with_actuation_delay(period: float):
    """A ``build_closed_loop(prebuild=...)`` that puts a ``OneStepActuationDelay`` between
    the controller stack and the station: the direct loop that ``simulate --over-lcm`` equals
    to the last bit."""
    def prebuild(builder, handles):
        delay = builder.AddNamedSystem("actuation_delay", OneStepActuationDelay(period))
        builder.Connect(handles.stack.port("leg_force_command"), delay.get_input_port())
        return delay.get_output_port()
    return prebuild
