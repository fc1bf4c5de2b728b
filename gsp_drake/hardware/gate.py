"""The station's command gate and safety envelope: what a platform's drives do each cycle with
the newest valid command, whatever the controller says (one compiled kernel, ``decide``).

Each cycle c (the step from t_c = c h) the gate either applies the forces of the newest valid
command or holds. A command answering status k applies in cycles k+1 ... k + N, N =
round(``command_expire`` / h), counted on the station's own cycles: nothing a command
carries extends its life. It holds (the drives' position loop: a PID on the leg lengths about
the lengths when the hold began, its gains shaped by the platform's leg-space inertia) when
there is no command yet, when the newest asks to hold or stop, when it has expired, and in a
protective stop. The envelope:

- every force (commanded, or the hold's own) is clamped to ``force_limit``
  (``FAULT_FORCE_CLAMPED``);
- a leg faster than ``velocity_limit``, or within ``stroke_margin`` of either end of the
  stroke, triggers a protective stop (``FAULT_PROTECTIVE_STOP``): the hold, kept until the
  controller re-arms the drives with a ``hold`` command and then a ``run`` command. At the
  re-arm a leg already inside the margin may stay there (its margin shrinks to where it is,
  less a quarter of the margin, and grows back as it leaves), so that the controller can
  drive it out; going deeper stops again.

The messages themselves (their tags, the session, the owner, the rate) are checked before the
gate by ``hardware.command_reader``; the gate sees only commands that passed.
"""

import dataclasses

import numpy as np
from numba import njit

from gsp_drake.lcmtypes import lcmt_gsp_command, lcmt_gsp_status

MODE_RUN = lcmt_gsp_command.MODE_RUN
MODE_HOLD = lcmt_gsp_command.MODE_HOLD
MODE_STOP = lcmt_gsp_command.MODE_STOP
FAULT_HOLD = lcmt_gsp_status.FAULT_HOLD
FAULT_COMMAND_EXPIRED = lcmt_gsp_status.FAULT_COMMAND_EXPIRED
FAULT_HOLD_COMMANDED = lcmt_gsp_status.FAULT_HOLD_COMMANDED
FAULT_NO_COMMAND = lcmt_gsp_status.FAULT_NO_COMMAND
FAULT_COMMAND_REFUSED = lcmt_gsp_status.FAULT_COMMAND_REFUSED
FAULT_STOPPING = lcmt_gsp_status.FAULT_STOPPING
FAULT_OTHER_CONTROLLER = lcmt_gsp_status.FAULT_OTHER_CONTROLLER
FAULT_FORCE_CLAMPED = lcmt_gsp_status.FAULT_FORCE_CLAMPED
FAULT_PROTECTIVE_STOP = lcmt_gsp_status.FAULT_PROTECTIVE_STOP
# The conditions in which the drives hold instead of applying the command.
HOLDING_BITS = (FAULT_NO_COMMAND | FAULT_STOPPING | FAULT_HOLD_COMMANDED |
                FAULT_COMMAND_EXPIRED | FAULT_PROTECTIVE_STOP)
REARM_SHRINK = 0.25  # at a re-arm, a leg inside the margin keeps it less this share of it

# The gate's state, one vector (float64), by name.
STATE = ("applied_sequence", "has_command", "sequence", "mode", *[f"force_{i}" for i in range(6)],
         "holding", *[f"hold_length_{i}" for i in range(6)],
         *[f"hold_force_{i}" for i in range(6)], "protective_stop", "rearm_hold_seen",
         *[f"margin_{i}" for i in range(6)], "stop", "expired_cycles", "hold_cycles",
         "protective_stops", "clamped_cycles", "first_protective_stop_cycle")
S = {name: k for k, name in enumerate(STATE)}
# Indices (the kernel's globals, frozen when it compiles).
_APPLIED, _HAS, _SEQ, _MODE, _FORCE = S["applied_sequence"], S["has_command"], S["sequence"], \
    S["mode"], S["force_0"]
_HOLDING, _HOLD_LENGTH, _HOLD_FORCE = S["holding"], S["hold_length_0"], S["hold_force_0"]
_PSTOP, _REARM, _MARGIN, _STOP = S["protective_stop"], S["rearm_hold_seen"], S["margin_0"], \
    S["stop"]
_EXPIRED, _HOLDS, _PSTOPS, _CLAMPED, _FIRST_PSTOP = S["expired_cycles"], S["hold_cycles"], \
    S["protective_stops"], S["clamped_cycles"], S["first_protective_stop_cycle"]
# The link status a cycle logs: the gate's decision, then the reader's counts (COUNTS).
DECISION = ("fault_bits", "applied_sequence", "command_age_s", "holding", "stop",
            "protective_stop")
COUNTS = ("refused_total", "refused_malformed", "refused_nonfinite", "refused_unauthenticated",
          "refused_session", "refused_inconsistent", "refused_stale",
          "refused_other_controller", "dropped_over_rate")
LINK_STATUS = DECISION + COUNTS
# The candidate a cycle hands the gate: new (0/1), sequence, mode, six forces.
CANDIDATE_SIZE = 9
# The gate's numbers (``GateParameters.vector``).
_P = ("period", "expire_cycles", "force_limit", "velocity_limit", "low", "high", "margin")


@njit(cache=True)
def decide(x: np.ndarray, p: np.ndarray, K: np.ndarray, D: np.ndarray, Ki: np.ndarray, cycle: float,
           candidate: np.ndarray, r: np.ndarray, v: np.ndarray, flags: float, new_x: np.ndarray,
           force: np.ndarray, decision: np.ndarray) -> None:
    """The gate at cycle ``cycle``: from the state ``x`` and the cycle's ``candidate`` (new,
    sequence, mode, forces), with the encoders ``r``, ``v`` (true lengths, velocities; a NaN
    reading gets no correction and trips nothing) and the reader's ``flags`` (bits to report:
    refused, another controller), writes the state after it (``new_x``), the forces to apply
    and ``decision`` (``DECISION``). Pure: the station may decide a cycle again with a later
    candidate (its last look) before it commits ``new_x``."""
    period, expire, limit, vmax, low, high, margin = p[0], p[1], p[2], p[3], p[4], p[5], p[6]
    new_x[:] = x
    if candidate[0] != 0.0:
        new_x[_HAS] = 1.0
        new_x[_SEQ] = candidate[1]
        new_x[_MODE] = candidate[2]
        for i in range(6):
            new_x[_FORCE + i] = candidate[3 + i]
        mode = candidate[2]
        if new_x[_PSTOP] != 0.0:  # a protective stop: re-armed by hold, then run
            if mode == MODE_HOLD:
                new_x[_REARM] = 1.0
            elif mode == MODE_RUN and new_x[_REARM] != 0.0:
                new_x[_PSTOP] = 0.0
                new_x[_REARM] = 0.0
                for i in range(6):
                    depth = min(r[i] - low, high - r[i])
                    if depth < margin:  # inside the margin: stays, may not go deeper
                        new_x[_MARGIN + i] = depth - REARM_SHRINK * margin
    tripped = False
    for i in range(6):
        depth = min(r[i] - low, high - r[i])
        if depth >= margin:
            new_x[_MARGIN + i] = margin
        elif depth > new_x[_MARGIN + i] + 2.0 * REARM_SHRINK * margin:  # leaving it again
            new_x[_MARGIN + i] = min(margin, depth - REARM_SHRINK * margin)
        if abs(v[i]) > vmax or depth < new_x[_MARGIN + i]:
            tripped = True
    if tripped and new_x[_PSTOP] == 0.0:
        new_x[_PSTOP] = 1.0
        new_x[_REARM] = 0.0
        new_x[_PSTOPS] += 1.0
        if new_x[_FIRST_PSTOP] < 0.0:
            new_x[_FIRST_PSTOP] = cycle
    bits = int(flags)
    stop = 0.0
    age = -1.0
    if new_x[_HAS] == 0.0:
        bits |= FAULT_NO_COMMAND
    else:
        age = (cycle - new_x[_SEQ]) * period
        mode = new_x[_MODE]
        if mode == MODE_STOP:
            bits |= FAULT_STOPPING
            stop = 1.0
        elif mode == MODE_HOLD:
            bits |= FAULT_HOLD_COMMANDED
        elif cycle - new_x[_SEQ] > expire:
            bits |= FAULT_COMMAND_EXPIRED
            new_x[_EXPIRED] += 1.0
    if new_x[_PSTOP] != 0.0:
        bits |= FAULT_PROTECTIVE_STOP
    new_x[_STOP] = stop
    if bits & HOLDING_BITS:
        bits |= FAULT_HOLD
        new_x[_HOLDS] += 1.0
        first = x[_HOLDING] == 0.0  # the hold begins: latch the lengths, integral from zero
        for i in range(6):
            total = 0.0 if first else x[_HOLD_FORCE + i]
            if not first:
                for j in range(6):
                    error = x[_HOLD_LENGTH + j] - r[j]
                    if not np.isfinite(error):
                        error = 0.0
                    total += K[i, j] * error
            for j in range(6):
                if np.isfinite(v[j]):
                    total -= D[i, j] * v[j]
            force[i] = total
        new_x[_HOLDING] = 1.0
        for i in range(6):
            if first:
                new_x[_HOLD_LENGTH + i] = r[i]
                new_x[_HOLD_FORCE + i] = 0.0
            else:
                step = 0.0
                for j in range(6):
                    error = x[_HOLD_LENGTH + j] - r[j]
                    if np.isfinite(error):
                        step += Ki[i, j] * error
                new_x[_HOLD_FORCE + i] = x[_HOLD_FORCE + i] + period * step
        applied = -1.0
    else:
        new_x[_HOLDING] = 0.0
        for i in range(6):
            force[i] = new_x[_FORCE + i]
        new_x[_APPLIED] = new_x[_SEQ]
        applied = new_x[_SEQ]
    clamped = False
    for i in range(6):
        if force[i] > limit:
            force[i] = limit
            clamped = True
        elif force[i] < -limit:
            force[i] = -limit
            clamped = True
        elif not np.isfinite(force[i]):  # cannot come from a checked command: hold at zero
            force[i] = 0.0
            clamped = True
    if clamped:
        bits |= FAULT_FORCE_CLAMPED
        new_x[_CLAMPED] += 1.0
    decision[0] = bits
    decision[1] = applied
    decision[2] = age
    decision[3] = new_x[_HOLDING]
    decision[4] = stop
    decision[5] = new_x[_PSTOP]


@dataclasses.dataclass(frozen=True)
class GateParameters:
    """The gate's numbers: ``period`` (s), ``command_expire`` (s), ``force_limit`` (N),
    ``velocity_limit`` (m/s), ``stroke_limits`` (m, true lengths), ``stroke_margin`` (m), and
    the hold's gains from ``hold_inertia`` (the leg-space inertia, kg), ``hold_frequency``
    (rad/s), ``hold_damping_ratio`` and ``hold_integral`` (1/s). ValueError naming a bad one.
    """

    period: float
    command_expire: float
    hold_inertia: np.ndarray
    hold_frequency: float
    stroke_limits: tuple[float, float]
    force_limit: float = np.inf
    velocity_limit: float = np.inf
    stroke_margin: float = 0.0
    hold_damping_ratio: float = 1.0
    hold_integral: float = 0.0

    def __post_init__(self) -> None:
        inertia = np.array(self.hold_inertia, dtype=float)
        if inertia.shape != (6, 6) or not np.all(np.isfinite(inertia)) or \
                not np.allclose(inertia, inertia.T) or np.linalg.eigvalsh(inertia).min() <= 0:
            raise ValueError("hold_inertia must be a symmetric positive definite (6, 6) "
                             f"matrix, got {np.array2string(inertia, threshold=40)}")
        for name in ("hold_frequency", "hold_damping_ratio", "hold_integral", "stroke_margin"):
            value = getattr(self, name)
            if not np.isfinite(value) or value < 0:
                raise ValueError(f"{name} must be finite and >= 0, got {value!r}")
        for name in ("period", "command_expire", "force_limit", "velocity_limit"):
            value = getattr(self, name)
            if not value > 0:
                raise ValueError(f"{name} must be > 0, got {value!r}")
        low, high = (float(v) for v in self.stroke_limits)
        if not low < high:
            raise ValueError(f"stroke_limits must be (low, high), got {self.stroke_limits}")

    @property
    def expire_cycles(self) -> int:
        """The cycles after the answered status in which a command may apply."""
        return int(round(self.command_expire / self.period))

    def vector(self) -> np.ndarray:
        """The numbers ``decide`` reads (``_P``'s order)."""
        low, high = self.stroke_limits
        return np.array([self.period, self.expire_cycles, self.force_limit,
                         self.velocity_limit, low, high, self.stroke_margin], dtype=float)

    def gains(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The hold's K (N/m), D (N s/m) and Ki (N/(m s)): the inertia times w^2, 2 zeta w
        and w^2 w_i, so that every mode of the platform brakes as s^2 + 2 zeta w s + w^2."""
        inertia = np.array(self.hold_inertia, dtype=float)
        omega = float(self.hold_frequency)
        K = inertia * omega ** 2
        return K, inertia * (2.0 * float(self.hold_damping_ratio) * omega), \
            K * float(self.hold_integral)


class CommandGate:
    """The gate of one station run: its state and the compiled ``decide``. ``decide(cycle,
    candidate, r, v, flags)`` computes a cycle's forces and decision (pending);
    ``commit()`` makes the pending state the gate's (when the step that applies it runs)."""

    def __init__(self, parameters: GateParameters) -> None:
        self.parameters = parameters
        self._p = parameters.vector()
        self._K, self._D, self._Ki = (np.ascontiguousarray(m) for m in parameters.gains())
        self.x = np.zeros(len(STATE))
        self.pending = np.zeros(len(STATE))
        self.force = np.zeros(6)
        self.decision = np.zeros(len(DECISION))
        self.reset()
        # Compile (or load) the kernel now, not in the first cycle.
        scratch = GateScratch()
        decide(self.x, self._p, self._K, self._D, self._Ki, 0.0, scratch.candidate,
               np.zeros(6), np.zeros(6), 0.0, scratch.x, scratch.force, scratch.decision)

    def reset(self) -> None:
        """The state of a run's start: nothing applied, no stop, the full stroke margin."""
        self.x[:] = 0.0
        self.x[S["applied_sequence"]] = -1.0
        self.x[S["first_protective_stop_cycle"]] = -1.0
        self.x[S["margin_0"]:S["margin_0"] + 6] = self.parameters.stroke_margin
        self.pending[:] = self.x

    def decide(self, cycle: int, candidate: np.ndarray, r: np.ndarray, v: np.ndarray,
               flags: int = 0, *, into: "GateScratch | None" = None) -> np.ndarray:
        """The forces of cycle ``cycle`` (written into ``into``'s arrays, default the gate's
        pending ones); see ``decide`` (the kernel)."""
        target: GateScratch | CommandGate = into or self
        new_x = self.pending if into is None else into.x
        decide(self.x, self._p, self._K, self._D, self._Ki, float(cycle), candidate, r, v,
               float(flags), new_x, target.force, target.decision)
        return target.force

    def commit(self) -> None:
        """The pending decision's state becomes the gate's."""
        self.x[:] = self.pending

    def counts(self) -> dict[str, int]:
        """The gate's own counts so far (committed)."""
        x = self.x
        return {"expired_cycles": int(x[S["expired_cycles"]]),
                "hold_cycles": int(x[S["hold_cycles"]]),
                "protective_stops": int(x[S["protective_stops"]]),
                "force_clamped_cycles": int(x[S["clamped_cycles"]])}


class GateScratch:
    """Arrays for a decision that is not the gate's (a status's provisional one)."""

    def __init__(self) -> None:
        self.x = np.zeros(len(STATE))
        self.force = np.zeros(6)
        self.decision = np.zeros(len(DECISION))
        self.candidate = np.zeros(CANDIDATE_SIZE)
