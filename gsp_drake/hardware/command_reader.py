"""The station's reading of the command channel: every message that arrived since the last
cycle, in arrival order (a bounded inbox, never only the newest), each checked before any of
it is used; the newest valid answer goes to the gate (``hardware.gate``).

A message is refused, counted by reason and never acted on, when it is:

- beyond ``max_rate`` messages in one cycle (``dropped_over_rate``: dropped as it arrives,
  not even decoded);
- not a whole ``lcmt_gsp_command`` ("malformed", "another type": ``refused_malformed``);
- of a wrong ``auth`` tag (``refused_unauthenticated``);
- carrying non-finite forces (``refused_nonfinite``) or an unknown mode (malformed);
- of another ``session`` than the station's (``refused_session``);
- from a controller other than the session's owner (``refused_other_controller``,
  ``FAULT_OTHER_CONTROLLER``);
- answering a status not yet sent, or carrying a ``utime`` other than the answered status's
  (``refused_inconsistent``);
- older than the command last chosen (``refused_stale``).

The first controller whose command passes owns the session; it releases it with a ``hold``
(but not in a protective stop, where the hold is the first half of its re-arm) or ``stop``
command, or by ``release_cycles`` cycles without a valid command of its own; then another may
take it. An answer to a status that is not yet due waits in the inbox for its
own cycle, so a quick controller's answer keeps one step of delay.
"""

import collections

import numpy as np

from gsp_drake.hardware.gate import CANDIDATE_SIZE, COUNTS
from gsp_drake.hardware.messages import MODE_HOLD, MODE_STOP, Command, decode_command, utime_of
from gsp_drake.lcmtypes import lcmt_gsp_status

_REASON_COUNT = {"another type": "refused_malformed", "malformed": "refused_malformed",
                 "unknown mode": "refused_malformed",
                 "unauthenticated": "refused_unauthenticated",
                 "non-finite forces": "refused_nonfinite"}


class CommandReader:
    """Checks the commands a station receives (see the module's docstring). ``on_message``
    is the bus's handler; ``read(cycle, answering_at_most)`` checks what arrived and returns
    the candidate for the gate (``candidate[0]`` 1 if there is a new one)."""

    def __init__(self, *, key: bytes | None, session: int, period: float, max_rate: int,
                 release_cycles: int) -> None:
        if max_rate < 1:
            raise ValueError(f"max_rate must be >= 1, got {max_rate!r}")
        self.key = key
        self.session = int(session)
        self.period = float(period)
        self.max_rate = int(max_rate)
        self.release_cycles = int(release_cycles)
        self.owner: int | None = None
        self.owners: list[int] = []  # every controller that owned the session, in order
        self.other_controllers: set[int] = set()
        self.counts = dict.fromkeys(COUNTS, 0)
        self.refused_by_reason: dict[str, int] = {}
        self.received = 0  # every message on the channel
        self.answered_zero = False  # a valid answer to status 0 (the start)
        self.last_valid_cycle = -1  # the cycle the owner's last valid command was read in
        self._inbox: collections.deque[bytes] = collections.deque()
        self._arrived = 0  # in this cycle's budget
        # valid commands not yet due, in arrival order
        self._waiting: list[Command] = []
        self._newest_sequence = -1  # of the command last chosen
        self.candidate = np.zeros(CANDIDATE_SIZE)
        self.flags = 0  # bits for the gate's decision of this cycle
        # Whether a hold command releases the session: not in a protective stop, where the
        # hold is the first half of the owner's re-arm (the station sets it every cycle).
        self.hold_releases = True
        self.status_flags = 0  # bits for the next status (refusals since the last one)

    def on_message(self, data: bytes) -> None:
        """The bus's handler: keeps the message for the next read, or drops it (counted) once
        ``max_rate`` have come in this cycle."""
        self.received += 1
        if self._arrived >= self.max_rate:
            self.counts["dropped_over_rate"] += 1
            return
        self._arrived += 1
        self._inbox.append(data)

    def new_cycle(self) -> None:
        """Opens the next cycle's budget of ``max_rate`` messages."""
        self._arrived = 0

    def _refuse(self, count: str, reason: str) -> None:
        self.counts[count] += 1
        self.counts["refused_total"] += 1
        self.refused_by_reason[reason] = self.refused_by_reason.get(reason, 0) + 1
        self.flags |= lcmt_gsp_status.FAULT_COMMAND_REFUSED

    def read(self, cycle: int, *, answering_at_most: int, published: int) -> np.ndarray:
        """Checks what arrived; the candidate for the gate's decision of ``cycle``: the newest
        valid command answering a status up to ``answering_at_most`` (``published``: the last
        status sent). ``self.flags`` says what was refused in this read."""
        self.flags = 0
        if self.owner is not None and self.last_valid_cycle >= 0 and \
                cycle - self.last_valid_cycle > self.release_cycles:
            self.owner = None  # released by silence: another controller may take it now
        inbox = self._inbox
        while inbox:
            self._check(inbox.popleft(), published)
        candidate = self.candidate
        candidate[0] = 0.0
        chosen = None
        keep = []
        for command in self._waiting:
            if command.status_sequence > answering_at_most:
                keep.append(command)  # not yet due: waits for its own cycle
            elif chosen is None or command.status_sequence >= chosen.status_sequence:
                chosen = command
        self._waiting = keep
        if chosen is not None:
            candidate[0] = 1.0
            candidate[1] = chosen.status_sequence
            candidate[2] = chosen.mode
            candidate[3:] = chosen.leg_forces
            self._newest_sequence = chosen.status_sequence
            self.last_valid_cycle = cycle
            if chosen.mode == MODE_STOP or (chosen.mode == MODE_HOLD and self.hold_releases):
                self.owner = None  # released: another controller may take the session
        self.status_flags |= self.flags
        return candidate

    def _check(self, data: bytes, published: int) -> None:
        command, why = decode_command(data, self.key)
        if command is None:
            self._refuse(_REASON_COUNT[why], why)
            return
        if command.session != self.session:
            self._refuse("refused_session", "another session")
            return
        if self.owner is not None and command.controller_id != self.owner:
            self._refuse("refused_other_controller", "another controller")
            self.other_controllers.add(command.controller_id)
            self.flags |= lcmt_gsp_status.FAULT_OTHER_CONTROLLER
            return
        k = command.status_sequence
        if k > published or k < 0 or command.utime != utime_of(k, self.period):
            self._refuse("refused_inconsistent", "inconsistent")
            return
        if k < self._newest_sequence or any(w.status_sequence > k for w in self._waiting):
            self._refuse("refused_stale", "stale")
            return
        if self.owner is None:
            self.owner = command.controller_id
            if not self.owners or self.owners[-1] != self.owner:
                self.owners.append(self.owner)
        if k == 0:
            self.answered_zero = True
        self._waiting.append(command)

    def take_status_flags(self) -> int:
        """The refusal bits since the last status (then cleared)."""
        flags, self.status_flags = self.status_flags, 0
        return flags
