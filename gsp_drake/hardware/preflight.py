"""Checks a program runs before anything starts (``prepare`` of ``gsp-drake hardware-sim`` and
``gsp-drake control``): each refusal is a ``ValueError`` of one line naming what is wrong and
how to fix it.

What LCM does without them (LCM 1.5, Drake 1.51, measured in network namespaces):

- ``lcm.LCM(url)`` raises ``RuntimeError("Couldn't create LCM")`` for a URL it cannot open,
  and prints the reason to the C stderr, on its own lines ("Error: Bad multicast IP address
  "999.1.1.1"", or a dozen lines on the multicast route). A URL it can open but with a bad
  option ("ttl=abc", an unknown argument) only prints a warning and opens.
- Without a route for the multicast group it fails at open: ``connect: Network is
  unreachable``, "LCM requires a valid multicast route" (naming a wrong address).
- ``pydrake.lcm.DrakeLcm(url)`` raises nothing in either case: it prints LCM's text and
  returns an object whose ``Publish`` and ``HandleSubscriptions`` silently do nothing. A
  program on it would start and wait for a peer that can never answer; hence these checks.

Nothing here sends a packet off the host: the route is read from the routing table (and
confirmed by the kernel's own lookup, a UDP ``connect``, which sends nothing) before LCM is
opened, so a host without a route is refused before any socket joins a group. Opening LCM on
a routed URL joins its group, as the program itself is about to.
"""

import contextlib
import errno
import ipaddress
import os
import socket
import struct
import sys
import tempfile
from collections.abc import Iterable, Iterator

LCM_DEFAULT_URL = "udpm://239.255.76.67:7667?ttl=0"  # LCM's own, for an empty URL
LCM_DEFAULT_GROUP, LCM_DEFAULT_PORT = "239.255.76.67", 7667
ROUTE_TABLE = "/proc/net/route"  # Linux: the main IPv4 routing table
_RTF_UP, _RTF_REJECT = 0x0001, 0x0200
ROUTE_HINT = "ip route add 224.0.0.0/4 dev lo"


def check_lcm_opens(url: str) -> None:
    """Whether LCM can use ``url`` on this host; ``memq://`` (in-process) always can.

    For ``udpm://GROUP:PORT?...``: GROUP must be a multicast address the host has a route
    for (a route covering it, a default route included), then ``lcm.LCM(url)`` must open it
    without an error or a warning. An empty URL is LCM's default (``LCM_DEFAULT_URL``
    environment variable, else ``udpm://239.255.76.67:7667?ttl=0``).

    Args:
        url: the LCM URL, as the scenario's ``lcm_url`` or ``--lcm-url`` gives it.

    Raises:
        ValueError: one line: "lcm_url = URL: LCM cannot open it: <LCM's reason>", "...: G is
            not a multicast group ...", or "...: no route for multicast group G on this
            host: add one, e.g. `ip route add 224.0.0.0/4 dev lo`".
    """
    if not isinstance(url, str):
        raise ValueError(f"lcm_url = {url!r}: must be a text, e.g. {LCM_DEFAULT_URL}")
    effective = url or os.environ.get("LCM_DEFAULT_URL") or LCM_DEFAULT_URL
    if effective.startswith("memq://"):
        return
    where = f"lcm_url = {url!r}"
    group_and_port = _udpm_group(effective, where)
    if group_and_port is not None:
        check_multicast_route(*group_and_port, where=where)
    _open_with_lcm(effective, where, group_and_port)


def check_multicast_route(group: str, port: int = LCM_DEFAULT_PORT, *,
                          where: str = "") -> None:
    """Whether this host routes the multicast ``group`` anywhere (sends nothing).

    Read from ``/proc/net/route`` (``multicast_route``); a group it has no route for is
    looked up by the kernel too (a UDP ``connect``, which sends no packet), so that a route
    of another table (policy routing) counts. Where there is no ``/proc/net/route``, the
    kernel's lookup alone decides.

    Args:
        group: an IPv4 multicast address ("239.255.76.67").
        port: the port the lookup names (routes do not depend on it).
        where: what the message starts with (e.g. "lcm_url = '...'").

    Raises:
        ValueError: "no route for multicast group G on this host: add one, e.g.
            `ip route add 224.0.0.0/4 dev lo`".
    """
    try:
        found = multicast_route(group) is not None
    except OSError:  # no /proc/net/route (not Linux, no /proc): the kernel's lookup says
        found = False
    if not found and not _kernel_routes(group, port):
        prefix = f"{where}: " if where else ""
        raise ValueError(f"{prefix}no route for multicast group {group} on this host: add one, "
                         f"e.g. `{ROUTE_HINT}` (as root; it keeps the traffic on this host)")


def multicast_route(group: str, table: str = ROUTE_TABLE) -> str | None:
    """The interface of the route ``table`` (``/proc/net/route``'s format) takes ``group``
    through: the longest prefix covering it among the routes up (a default route covers
    every group), ties to the lowest metric; None if none does, or if it is a reject route
    (unreachable, prohibit).

    Args:
        group: an IPv4 address.
        table: the table's file.

    Returns:
        The interface's name ("lo", "eth0"), or None.

    Raises:
        OSError: the table cannot be read.
    """
    address = int(ipaddress.IPv4Address(group))
    best = None  # (prefix length, -metric, iface, flags)
    with open(table) as rows:
        next(rows, None)  # the header
        for row in rows:
            fields = row.split()
            if len(fields) < 8:
                continue
            try:
                iface, flags, metric = fields[0], int(fields[3], 16), int(fields[6])
                destination, mask = _address(fields[1]), _address(fields[7])
            except ValueError:
                continue
            if not flags & _RTF_UP or address & mask != destination:
                continue
            key = (bin(mask).count("1"), -metric, iface, flags)
            if best is None or key[:2] > best[:2]:
                best = key
    if best is None or best[3] & _RTF_REJECT:
        return None
    return best[2]


def check_cpus(*cpus: int | None, **options: int | None) -> None:
    """Whether each CPU given is one this process may run on (``os.sched_getaffinity``).

    ``check_cpus(cpu=settings.cpu, helper_cpu=settings.helper_cpu)`` names each refusal by its
    parameter in backticks (```cpu```, ```helper_cpu```: the command line shows the flag);
    a CPU given by position is named as itself. None (an option not given) is skipped.

    Args:
        *cpus: CPU numbers, or None.
        **options: parameter name (``helper_cpu``) -> CPU number, or None.

    Raises:
        ValueError: e.g. "`cpu` 99: CPU 99 is not available here (this process may use CPUs
            0-1)", or "`cpu` True: not a CPU number".
    """
    allowed = _allowed_cpus()
    for name, cpu in [*((None, cpu) for cpu in cpus), *options.items()]:
        if cpu is None:
            continue
        label = f"`{name}` {cpu}: " if name else ""
        if isinstance(cpu, bool) or not isinstance(cpu, int):
            raise ValueError(f"{label or f'CPU {cpu!r}: '}not a CPU number (an integer "
                             f"such as {min(allowed)})")
        if cpu not in allowed:
            raise ValueError(f"{label}CPU {cpu} is not available here (this process may use "
                             f"{describe_cpus(allowed)})")


def describe_cpus(cpus: Iterable[int]) -> str:
    """A set of CPUs in words: "CPU 0", "CPUs 0-1", "CPUs 0, 2-5, 7"."""
    ordered = sorted(cpus)
    runs: list[list[int]] = []
    for cpu in ordered:
        if runs and cpu == runs[-1][1] + 1:
            runs[-1][1] = cpu
        else:
            runs.append([cpu, cpu])
    text = ", ".join(str(a) if a == b else f"{a}-{b}" for a, b in runs)
    return f"CPU {text}" if len(ordered) == 1 else f"CPUs {text}"


def _allowed_cpus() -> set[int]:
    if hasattr(os, "sched_getaffinity"):
        return os.sched_getaffinity(0)
    return set(range(os.cpu_count() or 1))


def _address(hex_text: str) -> int:
    """An address of ``/proc/net/route`` (the kernel's u32 in host byte order, as hex) as
    the integer of its dotted form."""
    return int.from_bytes(struct.pack("=I", int(hex_text, 16)), "big")


def _udpm_group(url: str, where: str) -> tuple[str, int] | None:
    """(group, port) of a ``udpm://`` URL whose group is an IPv4 address; None for another
    provider or a group that is no address at all (LCM's open says what is wrong). Refuses a
    unicast group, which LCM would try to join."""
    if not url.startswith("udpm://"):
        return None
    host_port = url[len("udpm://"):].split("?", 1)[0]
    host, _, port_text = host_port.partition(":")
    try:
        group = ipaddress.IPv4Address(host or LCM_DEFAULT_GROUP)
    except ValueError:
        return None
    if not group.is_multicast:
        raise ValueError(f"{where}: {group} is not a multicast group (224.0.0.0 to "
                         f"239.255.255.255): use e.g. {LCM_DEFAULT_URL}")
    try:
        port = int(port_text) if port_text else LCM_DEFAULT_PORT
    except ValueError:
        port = LCM_DEFAULT_PORT  # LCM refuses it at open, by name
    return str(group), port if 0 < port < 65536 else LCM_DEFAULT_PORT


def _kernel_routes(group: str, port: int) -> bool:
    """Whether the kernel has a route for ``group``: a UDP socket's ``connect`` looks it up
    and sends nothing (LCM checks the same way at open)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        try:
            probe.connect((group, port))
        except OSError as error:
            if error.errno in (errno.ENETUNREACH, errno.EHOSTUNREACH):
                return False
            raise
    return True


def _open_with_lcm(url: str, where: str, group_and_port: tuple[str, int] | None) -> None:
    """Opens and closes ``lcm.LCM(url)``, its stderr captured: its error, or a warning it
    printed while opening, is a refusal quoting it."""
    import lcm

    failure: BaseException | None
    with _c_stderr_captured() as said:
        try:
            handle = lcm.LCM(url)
        except (RuntimeError, OSError, ValueError) as error:
            failure = error
        else:
            failure = None
            del handle  # closed: lcm_destroy
    lines = [line.strip() for line in said[0].splitlines() if line.strip()]
    if failure is None and not lines:
        return
    text = " ".join(lines)
    if "valid multicast route" in text:  # a route the checks above did not see missing
        group = group_and_port[0] if group_and_port else "of the URL"
        raise ValueError(f"{where}: no route for multicast group {group} on this host: add "
                         f"one, e.g. `{ROUTE_HINT}` (as root; it keeps the traffic on this "
                         "host)")
    reason = lines[0].removeprefix("Error: ").removeprefix("Warning: ") if lines \
        else str(failure)
    reason = reason.split(" -- ", 1)[-1]  # "/project/lcm/lcm_udpm.c:226 -- unknown ..."
    if failure is not None:
        raise ValueError(f"{where}: LCM cannot open it: {reason} (give a URL such as "
                         f"{LCM_DEFAULT_URL})")
    raise ValueError(f"{where}: LCM opens it but warns: {reason}: correct the URL (e.g. "
                     f"{LCM_DEFAULT_URL})")


@contextlib.contextmanager
def _c_stderr_captured() -> Iterator[list[str]]:
    """File descriptor 2 into a temporary file for the block (LCM's C code prints there);
    yields a list that holds what was printed once the block is done. Another thread's
    writes in that time land there too: run it before any starts."""
    said: list[str] = []
    sys.stderr.flush()
    saved = os.dup(2)
    try:
        with tempfile.TemporaryFile() as sink:
            os.dup2(sink.fileno(), 2)
            try:
                yield said
            finally:
                os.dup2(saved, 2)
                sink.seek(0)
                said.append(sink.read().decode(errors="replace"))
    finally:
        os.close(saved)
