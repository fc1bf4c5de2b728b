"""The messages of the LCM link, ``lcmt_gsp_command`` and ``lcmt_gsp_status``: their fast
codecs (the wire layout packed directly, ~3 us where lcm-gen's classes take ~25), the checks
a message must pass where it is decoded, the bus URL's check and a paced station's real-time
clock. (The direct closed loop's model of the bus is ``simulation.lcm_link``.)

A message is refused where it is decoded: one that is not a whole message of its type (cut,
padded, another type on the channel: "another type", "malformed"), whose ``auth`` tag is not
the key's ("unauthenticated", ``hardware.auth``), with non-finite forces or readings, or an
unknown mode. What the station does with the commands that pass is
``hardware.command_reader`` (the session, the owner, the rate, expiry) and ``hardware.gate``
(the hold and the safety envelope).
"""

import math
import secrets
import struct
import typing
from collections.abc import Iterable

import numpy as np
from numpy.typing import ArrayLike

from gsp_drake.hardware.auth import TAG_BYTES, ZERO_TAG, sign, verify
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
# The messages' wire layout after the fingerprint (big-endian, as lcm-gen's encoders;
# tests/test_lcm_messages.py checks these against them). ``auth`` is the last field.
_COMMAND_LAYOUT = struct.Struct(">qqqq6db")
_STATUS_LAYOUT = struct.Struct(">qqq6d6d6diqq")
COMMAND_SIZE = 8 + _COMMAND_LAYOUT.size + TAG_BYTES
STATUS_SIZE = 8 + _STATUS_LAYOUT.size + TAG_BYTES


def fault_names(bits: int) -> list[str]:
    """The names of the fault bits set in ``bits`` (``FAULT_HOLD`` ...)."""
    return [name for name, bit in sorted(FAULT_BITS.items(), key=lambda kv: kv[1])
            if int(bits) & bit]


def new_identity() -> int:
    """A random non-zero signed 64-bit number: a station's session, a controller's id."""
    while True:
        value = int.from_bytes(secrets.token_bytes(8), "big", signed=True)
        if value:
            return value


def utime_of(sequence: int, period: float) -> int:
    """The ``utime`` of status ``sequence`` (its station time, us): the station's periodic
    time k h in microseconds, as every status and every command answering it carries."""
    return int(round(sequence * period * 1e6))


def _refusal(data: bytes, fingerprint: bytes, size: int, key: bytes | None) -> str:
    """Why a message is not a whole, authentic one of its type ("" if it is)."""
    if data[:8] != fingerprint:
        return "another type"
    if len(data) != size:
        return "malformed"
    if key is not None and not verify(key, data):
        return "unauthenticated"
    return ""


class Command(typing.NamedTuple):
    """A decoded command whose tag, forces and mode passed (forces as a tuple)."""

    utime: int
    status_sequence: int
    session: int
    controller_id: int
    leg_forces: tuple[float, ...]
    mode: int


def decode_command(data: bytes, key: bytes | None = None) -> tuple[Command | None, str]:
    """(the command, "") or (None, why): "another type" (not this type's fingerprint),
    "malformed" (cut or padded), "unauthenticated" (its tag is not ``key``'s), "non-finite
    forces", "unknown mode". Without a key the tag is not checked."""
    data = bytes(data)
    why = _refusal(data, _COMMAND_FINGERPRINT, COMMAND_SIZE, key)
    if why:
        return None, why
    v = _COMMAND_LAYOUT.unpack_from(data, 8)
    forces = v[4:10]
    if not all(map(math.isfinite, forces)):
        return None, "non-finite forces"
    if v[10] not in MODES:
        return None, "unknown mode"
    return Command(v[0], v[1], v[2], v[3], forces, v[10]), ""


def encode_command(*, utime: int, status_sequence: int, leg_forces: ArrayLike,
                   mode: int = MODE_RUN,
                   session: int = 0, controller_id: int = 0, key: bytes | None = None
                   ) -> bytes:
    """An ``lcmt_gsp_command`` as bytes, signed with ``key`` (None: a zero tag); ValueError
    for non-finite forces or a bad mode (a controller never sends what the station would
    refuse)."""
    forces = np.asarray(leg_forces, dtype=float).ravel().tolist()
    if len(forces) != 6 or not all(map(math.isfinite, forces)):
        raise ValueError(f"leg_forces must be six finite numbers, got {forces}")
    if mode not in MODES:
        raise ValueError(f"mode must be one of {sorted(MODES)}, got {mode!r}")
    return sign(key, _COMMAND_FINGERPRINT + _COMMAND_LAYOUT.pack(
        int(utime), int(status_sequence), int(session), int(controller_id), *forces,
        int(mode)) + ZERO_TAG)


class Status(typing.NamedTuple):
    """A decoded ``lcmt_gsp_status`` (the same fields but the tag; readings as tuples). A
    named tuple: a controller decodes one per status, and a frozen dataclass takes twice as
    long to make."""

    utime: int
    sequence: int
    session: int
    leg_lengths: tuple[float, ...]
    leg_velocities: tuple[float, ...]
    drive_currents: tuple[float, ...]
    fault_bits: int
    cycle_count: int
    missed_cycles: int


def decode_status(data: bytes, key: bytes | None = None) -> tuple[Status | None, str]:
    """(the status, "") or (None, why), as ``decode_command``; non-finite leg readings are
    "non-finite readings" (a controller never steps on them)."""
    data = bytes(data)
    why = _refusal(data, _STATUS_FINGERPRINT, STATUS_SIZE, key)
    if why:
        return None, why
    v = _STATUS_LAYOUT.unpack_from(data, 8)
    readings = v[3:15]
    if not all(map(math.isfinite, readings)):
        return None, "non-finite readings"
    return Status(v[0], v[1], v[2], v[3:9], v[9:15], v[15:21], v[21], v[22], v[23]), ""


def encode_status(*, utime: int, sequence: int, session: int, leg_lengths: Iterable[float],
                  leg_velocities: Iterable[float], drive_currents: Iterable[float],
                  fault_bits: int, cycle_count: int, missed_cycles: int = 0,
                  key: bytes | None = None) -> bytes:
    """An ``lcmt_gsp_status`` as bytes, signed with ``key`` (None: a zero tag); the readings
    as sequences of six floats."""
    return sign(key, _STATUS_FINGERPRINT + _STATUS_LAYOUT.pack(
        int(utime), int(sequence), int(session), *leg_lengths, *leg_velocities,
        *drive_currents, int(fault_bits), int(cycle_count), int(missed_cycles)) + ZERO_TAG)


class RealtimeClock:
    """The wall clock of a paced station: a status published more than half a period after
    its own time is a missed cycle (the station ran behind real time). Outside any Context:
    wall time is not state."""

    def __init__(self) -> None:
        import time

        self._now = time.perf_counter
        self._start: float | None = None  # the wall time of cycle 0 (``start``)
        self._missed = 0
        self._last_cycle = -1
        self.slipped_s = 0.0

    def start(self) -> None:
        """Cycle 0 is due now."""
        self._start = self._now()
        self._missed, self._last_cycle = 0, -1
        self.slipped_s = 0.0

    def wall_of(self, cycle: int, period: float) -> float:
        """The wall time (``time.perf_counter``) at which ``cycle`` is due."""
        if self._start is None:
            raise RuntimeError("RealtimeClock.wall_of before start()")
        return self._start + self.slipped_s + cycle * period

    def slip(self, seconds: float) -> None:
        """Lets the station's time fall ``seconds`` behind the wall clock for good."""
        self.slipped_s += seconds

    def missed(self, t: float, cycle: int, period: float = 0.0) -> int:
        """Missed cycles so far, counting ``cycle`` (at station time ``t``) once."""
        if self._start is not None and cycle > self._last_cycle:
            self._last_cycle = cycle
            if self._now() - self._start - self.slipped_s > t:
                self._missed += 1
        return self._missed


def check_lcm_url(url: str, *, allow_network: bool = False) -> str:
    """``url`` if it keeps traffic on this host: ``memq://``, or ``udpm://`` with ``ttl=0``
    (LCM's default when no ttl is given). ValueError for another scheme, a malformed URL, or
    a ttl above 0 without ``allow_network`` (the messages leave the host: anyone on the
    network can read them, and without a key command the platform). Returns a warning line,
    or "" (the caller prints it)."""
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
                             "this host (anyone on the network can read them): give "
                             "`allow_network` to mean it")
        return (f"warning: ttl={ttl}: status and commands leave this host; anyone on the "
                "network can read them (and, without `key_file`, command the platform)")
    return ""
