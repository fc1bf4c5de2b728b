"""The LCM messages: the committed Python types are lcm-gen's output of the committed .lcm
files, and what the station and the controller refuse of them."""

import hashlib
import hmac
import os
import shutil
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest

from gsp_drake import lcmtypes
from gsp_drake.hardware.auth import KeyFileError, read_key, write_key
from gsp_drake.hardware.messages import (
    FAULT_BITS,
    MODE_HOLD,
    MODE_RUN,
    check_lcm_url,
    decode_command,
    decode_status,
    encode_command,
    encode_status,
    fault_names,
)
from gsp_drake.hardware.programs import link_key
from gsp_drake.hardware.realtime import RealtimeSettings, realtime_settings
from gsp_drake.lcmtypes import lcmt_gsp_command, lcmt_gsp_status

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
                          mode=MODE_HOLD, session=-77, controller_id=2 ** 62)
    message = lcmt_gsp_command.decode(data)
    assert (message.utime, message.status_sequence, message.mode) == (12000, 12, MODE_HOLD)
    assert (message.session, message.controller_id) == (-77, 2 ** 62)
    assert list(message.leg_forces) == list(np.arange(6.0) - 2.5)
    assert message.auth == bytes(32)
    assert message.encode() == data
    status = lcmt_gsp_status()
    status.auth = bytes(32)
    status.utime, status.sequence, status.fault_bits = 5000, 5, 0b101
    status.session = 123
    status.leg_lengths = [1.1, 1.2, 1.3, 1.4, 1.5, 1.25]
    status.leg_velocities = [0.01 * k for k in range(6)]
    status.drive_currents = [-1.0, 2.0, 0.5, 0.0, 3.5, -2.25]
    status.cycle_count, status.missed_cycles = 5, 2
    decoded, why = decode_status(status.encode())
    assert why == ""
    assert set(lcmt_gsp_status.__slots__) == {*decoded._fields, "auth"}
    for field in decoded._fields:
        assert list(np.atleast_1d(getattr(decoded, field))) == list(
            np.atleast_1d(getattr(status, field))), field
    assert encode_status(**{f: getattr(status, f) for f in decoded._fields
                            if f != "cycle_count"}, cycle_count=5) == status.encode()


def test_command_round_trip():
    data = encode_command(utime=12000, status_sequence=12, leg_forces=np.arange(6.0),
                          mode=MODE_HOLD, session=5, controller_id=9)
    command, why = decode_command(data)
    assert why == ""
    assert (command.utime, command.status_sequence, command.mode) == (12000, 12, MODE_HOLD)
    assert (command.session, command.controller_id) == (5, 9)
    assert command.leg_forces == tuple(np.arange(6.0))  # immutable


def test_one_tag_computed_by_hand():
    # The rule a platform's own driver implements: HMAC-SHA256(key, the message's LCM
    # encoding with auth set to 32 zero bytes), written into auth.
    key = bytes.fromhex("00112233445566778899aabbccddeeff" * 2)
    message = lcmt_gsp_command()
    message.utime, message.status_sequence, message.session = 7000, 7, -12345
    message.controller_id, message.leg_forces, message.mode = 99, [1.5] * 6, MODE_RUN
    message.auth = bytes(32)
    unsigned = message.encode()
    message.auth = hmac.new(key, unsigned, hashlib.sha256).digest()
    signed = message.encode()
    assert signed[-32:] == hmac.new(key, unsigned, hashlib.sha256).digest()
    assert encode_command(utime=7000, status_sequence=7, session=-12345, controller_id=99,
                          leg_forces=[1.5] * 6, key=key) == signed
    assert decode_command(signed, key)[1] == ""
    assert decode_command(signed, bytes(32)) == (None, "unauthenticated")
    assert decode_command(unsigned, key) == (None, "unauthenticated")
    tampered = bytearray(signed)
    tampered[20] ^= 1  # one bit of the session
    assert decode_command(bytes(tampered), key) == (None, "unauthenticated")
    status = encode_status(utime=1000, sequence=1, session=4, leg_lengths=[1.2] * 6,
                           leg_velocities=[0.0] * 6, drive_currents=[0.0] * 6, fault_bits=0,
                           cycle_count=1, key=key)
    assert status[-32:] == hmac.new(key, status[:-32] + bytes(32), hashlib.sha256).digest()
    assert decode_status(status, key)[1] == ""
    assert decode_status(status, bytes(32)) == (None, "unauthenticated")


def test_key_files(tmp_path):
    path = write_key(tmp_path / "link.key")
    assert os.stat(path).st_mode & 0o777 == 0o600
    text = path.read_text().strip()
    assert len(text) == 64 and int(text, 16) >= 0
    assert read_key(path) == bytes.fromhex(text)
    with pytest.raises(KeyFileError, match="exists"):
        write_key(path)
    os.chmod(path, 0o640)
    with pytest.raises(KeyFileError, match="chmod 600"):
        read_key(path)
    bad = tmp_path / "bad.key"
    bad.write_text("abc\n")
    os.chmod(bad, 0o600)
    with pytest.raises(KeyFileError, match="64 hexadecimal"):
        read_key(bad)
    with pytest.raises(KeyFileError, match="No such file"):
        read_key(tmp_path / "missing.key")
    # Over udpm a key is needed unless insecure (then a warning); memq needs none. The
    # library names its parameters (the command line: --key, --insecure).
    udpm = "udpm://239.255.76.67:7667?ttl=0"
    with pytest.raises(ValueError, match="give `key_file` FILE .* or `insecure`"):
        link_key(udpm)
    assert link_key(udpm, insecure=True)[1].startswith("warning: `insecure`")
    assert link_key("memq://") == (None, "")
    os.chmod(path, 0o600)
    assert link_key(udpm, str(path)) == (bytes.fromhex(text), "")
    with pytest.raises(ValueError, match="`key_file` and `insecure`: give one of them"):
        link_key(udpm, str(path), insecure=True)


def test_the_programs_refuse_a_udpm_bus_without_a_key_and_a_bad_key(tmp_path, capsys):
    from gsp_drake.cli import main

    assert main(["lcm-key", str(tmp_path / "k")]) == 0
    assert "mode 0600" in capsys.readouterr().out
    assert main(["lcm-key", str(tmp_path / "k")]) == 2
    assert "exists" in capsys.readouterr().err
    os.chmod(tmp_path / "k", 0o644)
    for command in ("hardware-sim", "control"):
        extra = ["--controller", "pd"] if command == "control" else []
        assert main([command, "--scenario", "complex_trajectory", *extra,
                     "--out", str(tmp_path / "out")]) == 2
        err = capsys.readouterr().err
        assert "--key FILE" in err and "--insecure" in err and len(err.splitlines()) == 1
        assert main([command, "--scenario", "complex_trajectory", *extra,
                     "--out", str(tmp_path / "out"), "--key", str(tmp_path / "k")]) == 2
        err = capsys.readouterr().err
        assert "chmod 600" in err and len(err.splitlines()) == 1


def _raw_command(forces, mode=MODE_RUN):
    message = lcmt_gsp_command()
    message.leg_forces = list(forces)
    message.mode = mode
    message.auth = bytes(32)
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
    status.auth = bytes(32)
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
    with pytest.raises(ValueError, match="`allow_network`"):
        check_lcm_url("udpm://239.255.76.67:7667?ttl=1")
    assert "leave this host" in check_lcm_url("udpm://239.255.76.67:7667?ttl=1",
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
                       "--lcm-url", "udpm://239.255.76.67:7667?ttl=1", "--insecure"])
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
