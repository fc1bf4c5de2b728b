"""``gsp-drake hardware-sim`` and ``gsp-drake control`` as two processes over UDP multicast, in
a network namespace of the test's own (``ip netns``: its loopback only, multicast on, the
route 224.0.0.0/4 on lo), so no packet leaves it; with the link's key, and with a rogue
publisher (``tests/rogue_publisher.py``) and a second controller beside them. Needs root
(``.ci/run`` runs as root)."""

import json
import os
import shutil
import signal
import subprocess
import sys
import time
import uuid

import numpy as np
import pytest

from gsp_drake.control.registry import make_controller
from gsp_drake.hardware.auth import write_key
from gsp_drake.hardware.gate import LINK_STATUS
from gsp_drake.hardware.over_lcm import simulate_over_lcm
from gsp_drake.lcmtypes import lcmt_gsp_status
from gsp_drake.metrics import run_metrics
from gsp_drake.simulation.scenarios import load_scenario

URL = "udpm://239.255.76.67:7667?ttl=0"

pytestmark = pytest.mark.skipif(
    os.geteuid() != 0 or shutil.which("ip") is None,
    reason="a network namespace needs root and iproute2 (.ci/run has both)")


@pytest.fixture
def netns():
    name = f"gsp-test-{uuid.uuid4().hex[:8]}"
    subprocess.run(["ip", "netns", "add", name], check=True)
    try:
        for command in (["ip", "link", "set", "lo", "up"],
                        ["ip", "link", "set", "lo", "multicast", "on"],
                        ["ip", "route", "add", "224.0.0.0/4", "dev", "lo"]):
            subprocess.run(["ip", "netns", "exec", name, *command], check=True)
        yield name
    finally:
        subprocess.run(["ip", "netns", "del", name], check=False)


@pytest.fixture
def key(tmp_path):
    """A new key file for the link (``gsp-drake lcm-key``), mode 0600."""
    return str(write_key(tmp_path / "link.key"))


def _start(netns, *arguments, log, module="gsp_drake.cli"):
    """``python -m MODULE ARGUMENTS`` (default ``gsp-drake``) inside the namespace, its output
    to ``log``."""
    return subprocess.Popen(["ip", "netns", "exec", netns, sys.executable, "-m", module,
                             *arguments],
                            stdout=log, stderr=subprocess.STDOUT, env={
                                **os.environ, "PYTHONUNBUFFERED": "1"})


def _rogue(netns, kind, rate, duration, *, log, delay=0.0):
    """The rogue publisher inside the namespace (no key: what any process on the host can
    send), on CPU 0 where there are two: what the link does with its messages is under test,
    not a third process's share of the controller's CPU (on a rig the controller's CPU is its
    own: isolcpus)."""
    process = _start(netns, "--url", URL, "--kind", kind, "--rate", str(rate), "--duration",
                     str(duration), "--delay", str(delay), log=log,
                     module="tests.rogue_publisher")
    if len(os.sched_getaffinity(0)) >= 2:
        subprocess.run(["taskset", "-a", "-p", "-c", "0", str(process.pid)], check=False,
                       capture_output=True)
    return process


def _wait_for(path, text, timeout):
    """Waits until the log ``path`` contains ``text``."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if path.exists() and text in path.read_text():
            return
        time.sleep(0.05)
    raise AssertionError(f"{path} never said {text!r}:\n{path.read_text()}")


def _pinned(cpu, *, busy_wait):
    """Pinned to ``cpu`` where there are two, with both programs' LCM threads on CPU 0, the
    station's (off the controller's loop, which they would preempt); the controller
    busy-waits for its statuses, the station yields between cycles (its default: it spins
    calling sched_yield, so any other runnable thread gets its CPU;
    scripts/realtime_benchmark.py measures each way of waiting)."""
    if len(os.sched_getaffinity(0)) < 2:
        return []
    return ["--cpu", str(cpu), "--helper-cpu", "0", *(["--busy-wait"] if busy_wait else [])]


def _pair(netns, folder, duration, key, *, rogues=(), during=None, station_exits=(0,)):
    """One run of both programs with ``key`` (pinned where there are two CPUs: ``_pinned``),
    each rogue of ``rogues`` ((kind, rate, seconds, delay)) beside them, and ``during(
    station, controller)`` once the controller answers; (the controller's timing, the
    station's metrics, its timing)."""
    common = ["--scenario", "complex_trajectory", "--duration", str(duration), "--key", key]
    folder.mkdir()
    with open(folder / "station.log", "w") as station_log, \
            open(folder / "control.log", "w") as control_log, \
            open(folder / "rogue.log", "w") as rogue_log:
        station = _start(netns, "hardware-sim", *common, "--out", str(folder / "station"),
                         *_pinned(0, busy_wait=False), log=station_log)
        controller = _start(netns, "control", *common, "--controller", "finite_time_smc",
                            "--out", str(folder / "control"), *_pinned(1, busy_wait=True),
                            log=control_log)
        if rogues or during:
            _wait_for(folder / "control.log", "statuses from the station", timeout=60)
        started = [_rogue(netns, kind, rate, seconds, log=rogue_log, delay=delay)
                   for kind, rate, seconds, delay in rogues]
        if during is not None:
            during(station, controller)
        assert controller.wait(timeout=120) == 0, (folder / "control.log").read_text()
        assert station.wait(timeout=60) in station_exits, (folder / "station.log").read_text()
        for rogue in started:
            assert rogue.wait(timeout=30) == 0, (folder / "rogue.log").read_text()
    read = lambda name: json.loads((folder / name).read_text())  # noqa: E731
    return (read("control/timing.json"), read("station/station.json"),
            read("station/timing.json"))


def test_two_processes_at_1_khz_track_as_the_in_process_run(netns, tmp_path, key):
    duration = 10.0
    # The reference is the in-process run over LCM (memq, lockstep), which equals the direct
    # loop with one step of actuation delay to the last bit (tests/test_over_lcm.py).
    scenario = load_scenario("complex_trajectory", overlay=f"{{duration: {duration}}}")
    reference, _ = run_metrics(
        simulate_over_lcm(scenario, make_controller("finite_time_smc")).run)
    timing, metrics, station_timing = _pair(netns, tmp_path / "run", duration, key)
    assert timing["cycles"] == round(duration * 1000) + 1
    assert metrics["status"] == "ok"
    assert station_timing["authenticated"] and timing["authenticated"]
    assert station_timing["refused_total"] == 0
    assert station_timing["controllers"] == [timing["controller_id"]]
    assert set(station_timing) >= {"latency_p50_s", "latency_p99_s", "latency_max_s",
                                   "cycles", "late", "missed", "on_time_share"}
    assert {"compute_p50_s", "compute_p99_s"} <= set(timing)
    assert {"station_cycle_p50_s", "station_cycle_p99_s", "station_cycle_p999_s",
            "station_cycles_over_period", "station_cycles_over_period_alone"} <= \
        set(station_timing)
    assert station_timing["station_cycles_over_period_alone"] <= \
        station_timing["station_cycles_over_period"]
    ratio = np.array(metrics["average_tracking_error_m"]) / np.array(
        reference["average_tracking_error_m"])
    # The bounds (>= 99 % of statuses answered within the period, tracking within
    # 2x of the in-process run) are a timing target: scripts/realtime_benchmark.py measures
    # them over several runs against the in-process run of the same session (medians;
    # docs/guides/lcm.md has the figures). A single run on this shared VM misses them when
    # the host is busy. This run is held to what a working link meets on a busy host too
    # (the worst seen: 94 % answered, 2.9x); a station that holds or misses answers for
    # good takes it far past these. The link's rules are checked to the last bit over memq.
    assert timing["on_time_share"] >= 0.90, timing
    assert np.all(ratio < 4.0), ratio


def test_killed_controller_station_holds_then_a_new_controller_resumes(netns, tmp_path, key):
    duration = 6.0
    common = ["--scenario", "complex_trajectory", "--duration", str(duration), "--key", key]
    logs = {name: tmp_path / f"{name}.log" for name in ("station", "control", "again")}
    with open(logs["station"], "w") as station_log, open(logs["control"], "w") as first_log, \
            open(logs["again"], "w") as second_log:
        station = _start(netns, "hardware-sim", *common, "--out", str(tmp_path / "station"),
                         log=station_log)
        first = _start(netns, "control", *common, "--controller", "finite_time_smc",
                       "--out", str(tmp_path / "first"), log=first_log)
        _wait_for(logs["control"], "statuses from the station", timeout=60)
        time.sleep(1.5)
        os.kill(first.pid, signal.SIGKILL)  # the controller dies mid-run
        first.wait(timeout=10)
        _wait_for(logs["station"], "the drives hold the platform", timeout=10)
        time.sleep(0.5)
        second = _start(netns, "control", *common, "--controller", "finite_time_smc",
                        "--out", str(tmp_path / "second"), log=second_log)
        assert second.wait(timeout=60) == 0, logs["again"].read_text()
        # It held for longer than controller_release: the run is not "ok", it says so.
        assert station.wait(timeout=60) == 1, logs["station"].read_text()
    assert "held: no valid command from t =" in logs["station"].read_text()
    signals = np.load(tmp_path / "station" / "station.npz")
    link = signals["link_status"]
    bits = link[:, LINK_STATUS.index("fault_bits")].astype(int)
    applied = link[:, LINK_STATUS.index("applied_sequence")]
    expired = np.flatnonzero(bits & lcmt_gsp_status.FAULT_COMMAND_EXPIRED)
    assert expired.size, "the station never held"
    # The kill's hold is the longest run of expired cycles (a busy host can stall the
    # controller for a few ms anywhere, and the station holds for those cycles too).
    starts = np.r_[0, np.flatnonzero(np.diff(expired) > 1) + 1]
    lengths = np.diff(np.r_[starts, expired.size])
    hold = expired[starts[np.argmax(lengths)]]
    assert lengths.max() > 500, lengths.max()  # the 1.5 s until the new controller
    last_fresh = np.flatnonzero(applied[:hold] >= 0)[-1]
    # Within command_expire (5 ms) of the last command it applied, it holds and says so.
    assert hold - last_fresh <= 6
    assert np.all(bits[hold] & lcmt_gsp_status.FAULT_HOLD)
    resumed = hold + np.flatnonzero(applied[hold:] >= 0)[0]
    p = signals["true_position"]
    drift = np.linalg.norm(p[hold:resumed] - p[hold], axis=1)
    # Held within 1 mm of where it was when the hold began (0.1-0.4 mm in Case 2:
    # scripts/hold_study.py).
    assert drift.max() < 1e-3, drift.max()
    assert drift[-1] < 0.5e-3, drift[-1]
    # The new controller's commands answer newer statuses: the station runs on them (a
    # cycle may still hold if a command comes too late on a busy machine: that is timing,
    # tested above).
    assert np.mean(applied[resumed:] >= 0) > 0.95
    metrics = json.loads((tmp_path / "station" / "station.json").read_text())
    assert metrics["status"].startswith("held: no valid command from t = ")
    assert " to t = " in metrics["status"]  # and the new controller took over
    assert metrics["link"]["expired_cycles"] >= 1
    assert len(metrics["link"]["controllers"]) == 2  # the session changed hands
    second = json.loads((tmp_path / "second" / "control.json").read_text())
    assert second["status"] == "ok" and second["answered"] > 1000


def test_garbage_at_5_khz_leaves_the_link_on_time(netns, tmp_path, key):
    # Garbage at 5 kHz on the command channel: the station drops it undecoded past its rate
    # and refuses the rest; the share of statuses answered in time stays within one point
    # of a clean run of the same length.
    duration = 4.0
    clean, _, clean_station = _pair(netns, tmp_path / "clean", duration, key)
    timing, metrics, station = _pair(netns, tmp_path / "attacked", duration, key,
                                     rogues=[("garbage", 5000, 3.0, 0.5)])
    assert metrics["status"] == "ok"
    assert station["refused_malformed"] + station["dropped_over_rate"] > 10000
    assert station["on_time_share"] >= clean_station["on_time_share"] - 0.01, (
        station["on_time_share"], clean_station["on_time_share"])
    assert timing["on_time_share"] >= clean["on_time_share"] - 0.01


def test_forged_commands_and_statuses_move_nothing(netns, tmp_path, key):
    # What any process on the host can send without the key: stop commands, 200 N on every
    # leg, statuses that say the station stops (one sequence ahead, legs at 1.40 m). Both
    # programs refuse and count them; the run goes on to its end.
    duration = 3.0
    rogues = [("stop-commands", 50, 2.0, 0.5), ("commands", 500, 2.0, 0.5),
              ("stop-statuses", 200, 2.0, 0.5)]
    timing, metrics, station = _pair(netns, tmp_path / "attacked", duration, key,
                                     rogues=rogues)
    assert metrics["status"] == "ok"
    assert timing["cycles"] == round(duration * 1000) + 1  # not ended by a forged stop
    assert station["stop_reason"] == "duration reached"
    assert station["refused_unauthenticated"] > 1000 * 0.5
    assert station["controllers"] == [timing["controller_id"]]
    assert timing["statuses_refused_unauthenticated"] > 200
    control = json.loads((tmp_path / "attacked" / "control" / "control.json").read_text())
    assert control["refused_unauthenticated"] == timing["statuses_refused_unauthenticated"]
    forces = np.load(tmp_path / "attacked" / "station" / "station.npz")["leg_forces"]
    assert not np.any(np.all(forces == 200.0, axis=1))


def test_a_second_controller_is_refused_and_named(netns, tmp_path, key):
    duration = 4.0
    log = tmp_path / "second.log"
    second = {}

    def start_second(station, controller):
        second["log"] = open(log, "w")
        second["process"] = _start(
            netns, "control", "--scenario", "complex_trajectory", "--duration",
            str(duration), "--key", key, "--controller", "pd", "--out",
            str(tmp_path / "second"), log=second["log"])
        _wait_for(log, "statuses from the station", timeout=60)

    try:
        timing, metrics, station = _pair(netns, tmp_path / "run", duration, key,
                                         during=start_second)
        assert second["process"].wait(timeout=60) == 0, log.read_text()
    finally:
        if "log" in second:
            second["log"].close()
    other = json.loads((tmp_path / "second" / "control.json").read_text())
    assert metrics["status"] == "ok"
    assert station["refused_other_controller"] > 100
    assert station["controllers"] == [timing["controller_id"]]
    assert station["other_controllers"] == [other["timing"]["controller_id"]]
    station_log = (tmp_path / "run" / "station.log").read_text()
    assert "refusing another controller's commands" in station_log
    assert other["timing"]["controller_id"] in station_log  # the summary names it


def test_signals_end_each_program_honestly(netns, tmp_path, key):
    # SIGTERM on the controller: it sends hold, writes its files, exits 143; the station
    # holds and ends "held". SIGTERM on the station: "interrupted at t = ...", exit 143.
    duration = 6.0
    common = ["--scenario", "complex_trajectory", "--duration", str(duration), "--key", key]
    logs = {name: tmp_path / f"{name}.log" for name in ("s1", "c1", "s2", "c2")}

    opened = []

    def pair(n):
        opened.extend([open(logs[f"s{n}"], "w"), open(logs[f"c{n}"], "w")])
        station = _start(netns, "hardware-sim", *common, "--out", str(tmp_path / f"s{n}"),
                         log=opened[-2])
        controller = _start(netns, "control", *common, "--controller", "pd", "--out",
                            str(tmp_path / f"c{n}"), log=opened[-1])
        _wait_for(logs[f"c{n}"], "statuses from the station", timeout=60)
        time.sleep(1.0)
        return station, controller

    station, controller = pair(1)
    controller.send_signal(signal.SIGTERM)
    assert controller.wait(timeout=30) == 143, logs["c1"].read_text()
    control = json.loads((tmp_path / "c1" / "control.json").read_text())
    assert control["status"].startswith("interrupted at status ")
    assert "SIGTERM" in control["status"]
    assert (tmp_path / "c1" / "control.npz").exists()
    assert station.wait(timeout=60) == 1, logs["s1"].read_text()
    held = json.loads((tmp_path / "s1" / "station.json").read_text())
    assert held["status"].startswith("held: ")
    bits = np.load(tmp_path / "s1" / "station.npz")["link_status"][
        :, LINK_STATUS.index("fault_bits")].astype(int)
    assert np.any(bits & lcmt_gsp_status.FAULT_HOLD_COMMANDED)  # the hold it sent

    station, controller = pair(2)
    station.send_signal(signal.SIGTERM)
    assert station.wait(timeout=30) == 143, logs["s2"].read_text()
    cut = json.loads((tmp_path / "s2" / "station.json").read_text())
    assert cut["status"].startswith("interrupted at t = ") and "SIGTERM" in cut["status"]
    assert cut["link"]["status"] == cut["status"]
    timing = json.loads((tmp_path / "s2" / "timing.json").read_text())
    assert timing["status"] == cut["status"]
    assert controller.wait(timeout=30) == 0, logs["c2"].read_text()  # the last status
    for log in opened:
        log.close()


def test_a_runaway_controller_is_a_protective_stop_not_a_crash(netns, tmp_path, key):
    duration = 1.0
    common = ["--scenario", "complex_trajectory", "--duration", str(duration), "--key", key]
    with open(tmp_path / "station.log", "w") as station_log, \
            open(tmp_path / "control.log", "w") as control_log:
        station = _start(netns, "hardware-sim", *common, "--out", str(tmp_path / "station"),
                         log=station_log)
        controller = _start(netns, "control", *common, "--controller",
                            "tests.rogue_controllers:Runaway", "--out",
                            str(tmp_path / "control"), log=control_log)
        assert controller.wait(timeout=60) == 0, (tmp_path / "control.log").read_text()
        assert station.wait(timeout=60) == 1, (tmp_path / "station.log").read_text()
    text = (tmp_path / "station.log").read_text()
    assert "Traceback" not in text and "PROTECTIVE STOP" in text
    metrics = json.loads((tmp_path / "station" / "station.json").read_text())
    assert metrics["status"].startswith("held: protective stop from t = ")
    assert metrics["link"]["protective_stops"] >= 1
    assert metrics["link"]["force_clamped_cycles"] == 0  # 2000 N is the limit itself


def test_simulate_over_udpm_in_lockstep_is_the_memq_run_to_the_last_bit(netns, tmp_path, key):
    # Every message through the host's sockets, signed, each waited for: the same run.
    text = "{duration: 0.3}"
    common = ["simulate", "--scenario", "complex_trajectory", "--controller", "pd",
              "--over-lcm", "--scenario-text", text]
    with open(tmp_path / "udp.log", "w") as log:
        udp = _start(netns, *common, "--lcm-url", URL, "--key", key, "--out",
                     str(tmp_path / "udp"), log=log)
        assert udp.wait(timeout=120) == 0, (tmp_path / "udp.log").read_text()
    with open(tmp_path / "bare.log", "w") as log:
        bare = _start(netns, *common, "--lcm-url", URL, "--out", str(tmp_path / "bare"),
                      log=log)
        assert bare.wait(timeout=60) == 2  # udpm without a key: refused in one line
    assert "--insecure" in (tmp_path / "bare.log").read_text()
    scenario = load_scenario("complex_trajectory", overlay=text)
    memq = simulate_over_lcm(scenario, make_controller("pd"))
    signals = np.load(tmp_path / "udp" / "complex_trajectory_pd.npz")
    np.testing.assert_array_equal(signals["plant_state"], memq.run.signals["plant_state"])
    metrics = json.loads((tmp_path / "udp" / "complex_trajectory_pd.json").read_text())
    assert metrics["link"]["station"]["authenticated"]


def test_a_flood_of_commands_neither_ends_the_session_nor_hides_in_an_ok(netns, tmp_path, key):
    # Valid-looking unsigned commands as fast as a process can send them (tens of kHz) for
    # 1.5 s: the commands travel on their own port, so the controller still gets every
    # status; the station drops what is past its rate undecoded, refuses the rest, never
    # applies them, and its status says what it did.
    duration = 3.0
    timing, metrics, station = _pair(netns, tmp_path / "flooded", duration, key,
                                     rogues=[("commands", 40000, 1.5, 0.5)],
                                     station_exits=(0, 1))  # 1: it held, and says so
    assert timing["cycles"] == round(duration * 1000) + 1  # the session went on
    assert station["dropped_over_rate"] + station["refused_unauthenticated"] > 10000
    assert metrics["status"] == "ok" or metrics["status"].startswith("held: ")
    forces = np.load(tmp_path / "flooded" / "station" / "station.npz")["leg_forces"]
    assert not np.any(np.all(forces == 200.0, axis=1))
