"""The programs' checks before anything starts (gsp_drake/hardware/preflight.py): a URL LCM
cannot open, a host without a route for the multicast group, a CPU this process may not use;
each a one-line ValueError saying what to do.

A URL that LCM could open joins its multicast group, so such URLs are opened only inside a
network namespace of the test's own (``ip netns``: its loopback alone), with and without the
route 224.0.0.0/4 on lo; on the host only URLs refused before any socket is made."""

import ipaddress
import json
import os
import shutil
import struct
import subprocess
import sys
import uuid

import pytest

from gsp_drake.hardware import preflight
from gsp_drake.hardware.preflight import (
    check_cpus,
    check_lcm_opens,
    describe_cpus,
    multicast_route,
)

URL = "udpm://239.255.76.67:7667?ttl=0"
NO_ROUTE = (f"lcm_url = '{URL}': no route for multicast group 239.255.76.67 on this host: "
            "add one, e.g. `ip route add 224.0.0.0/4 dev lo` (as root; it keeps the traffic "
            "on this host)")
needs_netns = pytest.mark.skipif(
    os.geteuid() != 0 or shutil.which("ip") is None,
    reason="a network namespace needs root and iproute2 (.ci/run has both)")


# ------------------------------------------------------------------ on the host: no socket
def test_an_invalid_group_is_refused_by_lcm_by_name(capfd):
    with pytest.raises(ValueError) as refused:
        check_lcm_opens("udpm://999.1.1.1:7667?ttl=0")
    assert str(refused.value) == (
        "lcm_url = 'udpm://999.1.1.1:7667?ttl=0': LCM cannot open it: Bad multicast IP "
        "address \"999.1.1.1\" (give a URL such as udpm://239.255.76.67:7667?ttl=0)")
    assert capfd.readouterr().err == ""  # LCM's own printout is taken into the message


def test_an_unknown_provider_and_a_unicast_group_are_refused():
    with pytest.raises(ValueError, match="LCM cannot open it: LCM provider \"udmp\" not found"):
        check_lcm_opens("udmp://239.255.76.67:7667?ttl=0")
    with pytest.raises(ValueError, match=r"^lcm_url = 'udpm://10.1.2.3:7667\?ttl=0': 10.1.2.3 "
                       "is not a multicast group"):
        check_lcm_opens("udpm://10.1.2.3:7667?ttl=0")
    with pytest.raises(ValueError, match="must be a text"):
        check_lcm_opens(None)


def test_memq_is_always_open():
    check_lcm_opens("memq://")


def _table(tmp_path, *rows):
    """A routing table in /proc/net/route's format (addresses as the kernel's u32 in host
    order, hex)."""
    def hex_of(address):
        return f"{struct.unpack('=I', ipaddress.IPv4Address(address).packed)[0]:08X}"

    lines = ["Iface\tDestination\tGateway \tFlags\tRefCnt\tUse\tMetric\tMask\t\tMTU\tWindow"
             "\tIRTT"]
    for iface, destination, mask, flags, metric in rows:
        lines.append(f"{iface}\t{hex_of(destination)}\t00000000\t{flags:04X}\t0\t0\t{metric}"
                     f"\t{hex_of(mask)}\t0\t0\t0")
    path = tmp_path / "route"
    path.write_text("\n".join(lines) + "\n")
    return str(path)


def test_the_route_table_is_read_longest_prefix_first(tmp_path):
    group = "239.255.76.67"
    default = ("eth0", "0.0.0.0", "0.0.0.0", 0x3, 0)
    subnet = ("eth0", "192.0.2.0", "255.255.255.0", 0x1, 0)
    multicast = ("lo", "224.0.0.0", "240.0.0.0", 0x1, 0)
    assert multicast_route(group, _table(tmp_path, default, subnet)) == "eth0"  # the default
    assert multicast_route(group, _table(tmp_path, default, multicast)) == "lo"
    assert multicast_route(group, _table(tmp_path, subnet)) is None
    assert multicast_route(group, _table(tmp_path)) is None
    down = ("lo", "224.0.0.0", "240.0.0.0", 0x0, 0)
    assert multicast_route(group, _table(tmp_path, down, subnet)) is None
    unreachable = ("lo", "224.0.0.0", "240.0.0.0", 0x201, 0)  # ip route add unreachable ...
    assert multicast_route(group, _table(tmp_path, default, unreachable)) is None
    assert multicast_route("224.0.0.1", _table(tmp_path, ("eth1", "224.0.0.0", "240.0.0.0",
                                                          0x1, 5), multicast)) == "lo"


def test_this_hosts_own_table_is_read():
    if not os.path.exists(preflight.ROUTE_TABLE):
        pytest.skip("no /proc/net/route here")
    route = multicast_route("239.255.76.67")
    assert route is None or isinstance(route, str)


# --------------------------------------------------------------------- in a namespace
CHECK = """
import json, sys
from gsp_drake.hardware import preflight
url, how = sys.argv[1], sys.argv[2]
try:
    if how == "check":
        preflight.check_lcm_opens(url)
    else:  # LCM's open alone (where there is no /proc/net/route): its own route check
        preflight._open_with_lcm(url, f"lcm_url = {url!r}", ("239.255.76.67", 7667))
    print(json.dumps({"refused": None}))
except ValueError as error:
    print(json.dumps({"refused": str(error)}))
"""


@pytest.fixture
def namespace():
    """``make(route)``: a network namespace of the test's own, its loopback up with
    multicast on, with the route 224.0.0.0/4 on lo or without (no route for any multicast
    group there, nor any other interface); deleted after the test."""
    made = []

    def make(route):
        name = f"gsp-preflight-{uuid.uuid4().hex[:8]}"
        subprocess.run(["ip", "netns", "add", name], check=True)
        made.append(name)
        commands = [["ip", "link", "set", "lo", "up"],
                    ["ip", "link", "set", "lo", "multicast", "on"]]
        if route:
            commands.append(["ip", "route", "add", "224.0.0.0/4", "dev", "lo"])
        for command in commands:
            subprocess.run(["ip", "netns", "exec", name, *command], check=True)
        return name

    yield make
    for name in made:
        subprocess.run(["ip", "netns", "del", name], check=False)


def _check_in(name, url, how="check"):
    """(what the check said, the process's stderr) inside namespace ``name``."""
    done = subprocess.run(["ip", "netns", "exec", name, sys.executable, "-c", CHECK, url, how],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.splitlines()[-1])["refused"], done.stderr


@needs_netns
def test_a_host_without_a_multicast_route_is_refused_before_lcm_opens(namespace):
    name = namespace(route=False)
    refused, stderr = _check_in(name, URL)
    assert refused == NO_ROUTE
    assert stderr == ""  # refused before LCM was opened: none of its printout
    # Without the table (another OS), LCM's own failure says the same, in one line.
    refused, stderr = _check_in(name, URL, how="lcm")
    assert refused == NO_ROUTE and stderr == ""


@needs_netns
def test_a_host_with_the_route_is_accepted_and_bad_options_refused(namespace):
    name = namespace(route=True)
    assert _check_in(name, URL) == (None, "")
    assert _check_in(name, "udpm://") == (None, "")  # LCM's default group and port
    refused, _ = _check_in(name, "udpm://239.255.76.67:99999?ttl=0")
    assert refused.endswith("LCM cannot open it: Bad multicast port \"99999\" (give a URL "
                            "such as udpm://239.255.76.67:7667?ttl=0)")
    refused, _ = _check_in(name, "udpm://239.255.76.67:7667?ttl=abc")
    assert "LCM opens it but warns: Invalid value for ttl: correct the URL" in refused


# ------------------------------------------------------------------------------- CPUs
def test_a_cpu_this_process_may_not_use_is_refused_by_its_option():
    allowed = os.sched_getaffinity(0)
    mine = describe_cpus(allowed)
    with pytest.raises(ValueError) as refused:
        check_cpus(cpu=99, helper_cpu=min(allowed))
    assert str(refused.value) == (f"`cpu` 99: CPU 99 is not available here (this process may "
                                  f"use {mine})")
    with pytest.raises(ValueError, match=r"^`helper_cpu` 99: CPU 99 is not available here"):
        check_cpus(cpu=min(allowed), helper_cpu=99)
    with pytest.raises(ValueError, match=r"^CPU -1 is not available here"):
        check_cpus(-1)
    with pytest.raises(ValueError, match=r"^`cpu` True: not a CPU number"):
        check_cpus(cpu=True)


def test_the_processs_own_cpus_are_accepted():
    allowed = os.sched_getaffinity(0)
    check_cpus(*allowed)
    check_cpus(cpu=min(allowed), helper_cpu=max(allowed))
    check_cpus(None, cpu=None, helper_cpu=None)  # options not given


def test_cpus_in_words():
    assert describe_cpus({0}) == "CPU 0"
    assert describe_cpus({0, 1}) == "CPUs 0-1"
    assert describe_cpus({7, 0, 2, 3, 4}) == "CPUs 0, 2-4, 7"
