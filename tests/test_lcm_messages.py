"""The LCM messages: the committed Python types are lcm-gen's output of the committed .lcm
files, and what the station and the controller refuse of them."""

import os
import shutil
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest

from gsp_drake import lcmtypes
from gsp_drake.hardware.realtime import RealtimeSettings, realtime_settings
from gsp_drake.lcmtypes import lcmt_gsp_command, lcmt_gsp_status
from gsp_drake.simulation.lcm_link import (
    FAULT_BITS,
    MODE_HOLD,
    MODE_RUN,
    check_lcm_url,
    decode_command,
    decode_status,
    encode_command,
    fault_names,
)

TYPES = Path(lcmtypes.__file__).parent


def _lcm_gen():
    found = shutil.which("lcm-gen") or str(Path(sys.executable).parent / "lcm-gen")
    if not Path(found).exists():
        pytest.fail("lcm-gen is not installed: the lcm package (a dependency) ships it")
    return found


def _without_version(text):
    return [line for line in text.splitlines() if not line.startswith("lcm-gen ")]


def test_committed_types_are_lcm_gen_output(tmp_path):
    definitions = sorted(TYPES.glob("*.lcm"))
    assert [d.name for d in definitions] == ["lcmt_gsp_command.lcm", "lcmt_gsp_status.lcm"]
    subprocess.run([_lcm_gen(), "-p", "--ppath", str(tmp_path), *map(str, definitions)],
                   check=True, capture_output=True)
    generated = sorted((tmp_path / "lcmtypes").glob("*.py"))
    committed = sorted(TYPES.glob("*.py"))
    assert [g.name for g in generated] == [c.name for c in committed]
    for new, old in zip(generated, committed):
        assert _without_version(new.read_text()) == _without_version(old.read_text()), (
            f"{old.name} differs from lcm-gen's output: regenerate it (docs/guides/lcm.md, "
            "the messages)")


def test_status_fields_and_fault_bits():
    status = lcmt_gsp_status()
    assert len(status.leg_lengths) == len(status.leg_velocities) == 6
    assert len(status.drive_currents) == 6
    bits = sorted(FAULT_BITS.values())
    assert bits == [1 << k for k in range(len(bits))]  # one bit each
    assert fault_names(FAULT_BITS["FAULT_HOLD"] | FAULT_BITS["FAULT_COMMAND_EXPIRED"]) == [
        "FAULT_HOLD", "FAULT_COMMAND_EXPIRED"]


def test_the_fast_codecs_are_the_generated_ones():
    data = encode_command(utime=12000, status_sequence=12, leg_forces=np.arange(6.0) - 2.5,
                          mode=MODE_HOLD)
    message = lcmt_gsp_command.decode(data)
    assert (message.utime, message.status_sequence, message.mode) == (12000, 12, MODE_HOLD)
    assert list(message.leg_forces) == list(np.arange(6.0) - 2.5)
    assert message.encode() == data
    status = lcmt_gsp_status()
    status.utime, status.sequence, status.fault_bits = 5000, 5, 0b101
    status.leg_lengths = [1.1, 1.2, 1.3, 1.4, 1.5, 1.25]
    status.leg_velocities = [0.01 * k for k in range(6)]
    status.drive_currents = [-1.0, 2.0, 0.5, 0.0, 3.5, -2.25]
    status.cycle_count, status.missed_cycles = 5, 2
    decoded, why = decode_status(status.encode())
    assert why == ""
    for field in lcmt_gsp_status.__slots__:
        assert list(np.atleast_1d(getattr(decoded, field))) == list(
            np.atleast_1d(getattr(status, field))), field


def test_command_round_trip():
    data = encode_command(utime=12000, status_sequence=12, leg_forces=np.arange(6.0),
                          mode=MODE_HOLD)
    command, why = decode_command(data)
    assert why == ""
    assert (command.utime, command.status_sequence, command.mode) == (12000, 12, MODE_HOLD)
    np.testing.assert_array_equal(command.leg_forces, np.arange(6.0))
    assert not command.leg_forces.flags.writeable


def _raw_command(forces, mode=MODE_RUN):
    message = lcmt_gsp_command()
    message.leg_forces = list(forces)
    message.mode = mode
    return message.encode()


@pytest.mark.parametrize(("data", "why"), [
    (lambda: _raw_command([1.0] * 6)[:-3], "malformed"),
    (lambda: _raw_command([1.0] * 6) + b"\0", "malformed"),
    (lambda: b"", "another type"),
    (lambda: lcmt_gsp_status().encode(), "another type"),
    (lambda: _raw_command([1.0, np.nan, 1.0, 1.0, 1.0, 1.0]), "non-finite forces"),
    (lambda: _raw_command([1.0, 1.0, np.inf, 1.0, 1.0, 1.0]), "non-finite forces"),
    (lambda: _raw_command([1.0] * 6, mode=7), "unknown mode"),
])
def test_refused_commands(data, why):
    assert decode_command(data()) == (None, why)


def test_a_controller_never_sends_a_non_finite_force():
    with pytest.raises(ValueError, match="six finite"):
        encode_command(utime=0, status_sequence=0, leg_forces=[np.nan] * 6)
    with pytest.raises(ValueError, match="mode"):
        encode_command(utime=0, status_sequence=0, leg_forces=np.zeros(6), mode=5)


def test_refused_statuses():
    status = lcmt_gsp_status()
    assert decode_status(status.encode())[1] == ""
    status.leg_lengths = [1.2] * 5 + [np.nan]
    assert decode_status(status.encode()) == (None, "non-finite readings")
    assert decode_status(encode_command(utime=0, status_sequence=0,
                                        leg_forces=np.zeros(6)))[1] == "another type"
    assert decode_status(lcmt_gsp_status().encode()[:20])[1] == "malformed"


def test_bus_urls():
    assert check_lcm_url("udpm://239.255.76.67:7667?ttl=0") == ""
    assert check_lcm_url("udpm://239.255.76.67:7667") == ""  # LCM's default ttl is 0
    assert check_lcm_url("memq://") == ""
    with pytest.raises(ValueError, match="--allow-network"):
        check_lcm_url("udpm://239.255.76.67:7667?ttl=1")
    assert "unauthenticated" in check_lcm_url("udpm://239.255.76.67:7667?ttl=1",
                                              allow_network=True)
    for url, match in (("tcpq://localhost:7700", "scheme"), ("udpm://239.1.1.1", "port"),
                       ("udpm://239.1.1.1:7667?ttl=x", "invalid literal"),
                       ("239.1.1.1", "must be memq")):
        with pytest.raises(ValueError, match=match):
            check_lcm_url(url)


def test_the_programs_refuse_a_bus_off_the_host(tmp_path, capsys):
    from gsp_drake.cli import main

    for command in ("hardware-sim", "control"):
        status = main([command, "--scenario", "complex_trajectory", "--out", str(tmp_path),
                       "--lcm-url", "udpm://239.255.76.67:7667?ttl=1"])
        assert status == 2
        assert "--allow-network" in capsys.readouterr().err


def test_the_programs_refuse_an_in_process_bus_and_a_negative_wait(tmp_path, capsys):
    from gsp_drake.cli import main

    assert main(["control", "--scenario", "complex_trajectory", "--controller", "pd",
                 "--out", str(tmp_path), "--lcm-url", "memq://"]) == 2
    assert "simulate --over-lcm" in capsys.readouterr().err
    assert main(["hardware-sim", "--scenario", "complex_trajectory", "--out", str(tmp_path),
                 "--wait-for-controller", "-1"]) == 2
    assert "must be a number >= 0" in capsys.readouterr().err


@pytest.fixture
def helper_thread():
    """A second thread of this process (as LCM's socket reader is), alive for the test."""
    started, stop = threading.Event(), threading.Event()
    thread = threading.Thread(target=lambda: (started.set(), stop.wait(10)))
    thread.start()
    started.wait(5)
    yield thread
    stop.set()
    thread.join()


def test_realtime_settings_pin_the_loop_and_leave_lcm_threads_free(helper_thread):
    # The LCM library reads its socket in a thread of its own: pinned beside the busy loop
    # it delivers late (gsp_drake/hardware/realtime.py), so only the calling thread is pinned.
    free = os.sched_getaffinity(helper_thread.native_id)
    mine = os.sched_getaffinity(0)
    cpu = min(mine)
    with realtime_settings(RealtimeSettings(cpu=cpu, gc="on")) as applied:
        assert applied["cpu"] == cpu
        assert os.sched_getaffinity(0) == {cpu}
        assert os.sched_getaffinity(helper_thread.native_id) == free
    assert os.sched_getaffinity(0) == mine
    with pytest.raises(ValueError, match="cpu = -1"):
        RealtimeSettings(cpu=-1)


def test_helper_cpu_pins_the_other_threads_off_the_loops_cpu_and_restores_them(helper_thread):
    # Left free, LCM's threads land on the loop's CPU and preempt it twice a cycle
    # (gsp_drake/hardware/realtime.py): helper_cpu gives them a CPU of their own.
    tid = helper_thread.native_id
    free = os.sched_getaffinity(tid)
    mine = os.sched_getaffinity(0)
    loop_cpu, helper_cpu = min(mine), max(mine)
    with realtime_settings(RealtimeSettings(cpu=loop_cpu, helper_cpu=helper_cpu,
                                            gc="on")) as applied:
        assert applied["cpu"] == loop_cpu and applied["helper_cpu"] == helper_cpu
        assert os.sched_getaffinity(0) == {loop_cpu}
        assert os.sched_getaffinity(tid) == {helper_cpu}
        assert applied.get("involuntary_switches") is None  # counted when the block ends
    assert os.sched_getaffinity(0) == mine
    assert os.sched_getaffinity(tid) == free
    assert applied["involuntary_switches"] >= 0 and applied["voluntary_switches"] >= 0
    with pytest.raises(ValueError, match="helper_cpu = -2"):
        RealtimeSettings(helper_cpu=-2)
    with pytest.raises(ValueError, match="helper_cpu = 4096: this process may run on CPUs"):
        with realtime_settings(RealtimeSettings(helper_cpu=4096)):
            pass


@pytest.mark.skipif(os.geteuid() != 0, reason="SCHED_FIFO needs root (.ci/run has it)")
def test_realtime_priority_puts_helper_threads_one_above_the_loop_and_restores_them(
        helper_thread):
    # Under SCHED_FIFO a spinning loop starves any thread of the normal class on its CPU:
    # LCM's receive thread must be above it (gsp_drake/hardware/realtime.py).
    tid = helper_thread.native_id
    before = os.sched_getscheduler(tid)
    with realtime_settings(RealtimeSettings(priority=10, gc="on")) as applied:
        assert applied["priority"] == 10
        assert os.sched_getscheduler(0) == os.SCHED_FIFO
        assert os.sched_getparam(0).sched_priority == 10
        assert os.sched_getscheduler(tid) == os.SCHED_FIFO
        assert os.sched_getparam(tid).sched_priority == 11
    assert os.sched_getscheduler(0) == os.SCHED_OTHER
    assert os.sched_getscheduler(tid) == before
