"""The station and the controller over LCM in one process (memq://, in lockstep): the same code
as ``gsp-drake hardware-sim`` and ``gsp-drake control``, checked against the direct closed
loop, and what the station does with bad, forged, stale, late or missing commands: the
session, its owner, expiry on the station's clock, the rate limit and the safety envelope."""

import json
import secrets

import numpy as np
import pytest

from gsp_drake.control.registry import make_controller
from gsp_drake.hardware.controller_program import ControllerNode
from gsp_drake.hardware.gate import LINK_STATUS, GateParameters
from gsp_drake.hardware.link import with_actuation_delay
from gsp_drake.hardware.messages import (
    COMMAND_CHANNEL,
    MODE_HOLD,
    MODE_RUN,
    MODE_STOP,
    encode_command,
    encode_status,
    utime_of,
)
from gsp_drake.hardware.over_lcm import simulate_over_lcm
from gsp_drake.lcmtypes import lcmt_gsp_command, lcmt_gsp_status
from gsp_drake.metrics import run_metrics
from gsp_drake.simulation.closed_loop import build_closed_loop, simulate
from gsp_drake.simulation.scenarios import load_scenario

H = 1e-3
SESSION, OWNER, OTHER = 0x5E55_1011, 0x0C0_FFEE, 0xBAD_C0DE
KEY = bytes(range(32))


def _scenario(duration, **overlay):
    text = json.dumps({"duration": duration, **overlay})
    return load_scenario("complex_trajectory", overlay=text)


def _run(scenario, name="pd", **kwargs):
    """``simulate_over_lcm`` with the session and the controller's id fixed (a forger in
    the test may know them: a process that holds the key)."""
    return simulate_over_lcm(scenario, make_controller(name), session=SESSION,
                             controller_id=OWNER, **kwargs)


def _command(k, forces, *, mode=MODE_RUN, session=SESSION, controller=OWNER, key=None,
             utime=None):
    return encode_command(utime=utime_of(k, H) if utime is None else utime,
                          status_sequence=k, leg_forces=forces, mode=mode, session=session,
                          controller_id=controller, key=key)


def _column(run, name):
    return run.run.signals["link_status"][:, LINK_STATUS.index(name)]


def _bits(run):
    return _column(run, "fault_bits").astype(int)


@pytest.mark.parametrize("name", ["finite_time_smc", "adaptive_pid", "super_twisting"])
def test_over_memq_equals_the_direct_loop_with_one_step_of_actuation_delay(name):
    scenario = _scenario(0.3)
    over = simulate_over_lcm(scenario, make_controller(name))
    direct = simulate(build_closed_loop(scenario, make_controller(name),
                                        prebuild=with_actuation_delay(scenario.time_step)))
    assert over.run.status == direct.status == "ok"
    a, b = over.run.signals["plant_state"], direct.signals["plant_state"]
    assert a.shape == b.shape == (301, b.shape[1])
    np.testing.assert_array_equal(a, b)  # to the last bit, not only to round-off
    # What the drives got: hold (zero at rest) at t_0, then the command of the step before.
    np.testing.assert_array_equal(over.run.signals["leg_forces"][1:],
                                  direct.signals["leg_forces"][:-1])
    assert over.station_timing.on_time_share == 1.0
    assert over.controller_timing.cycles == 301


def test_case2_over_lcm_tracks_within_2x_of_the_direct_run_and_differs_from_a_sensor_delay():
    scenario = _scenario(2.0)
    over = simulate_over_lcm(scenario, make_controller("finite_time_smc"))
    direct = simulate(build_closed_loop(scenario, "finite_time_smc"))
    over_metrics, _ = run_metrics(over.run)
    direct_metrics, _ = run_metrics(direct)
    ratio = np.array(over_metrics["average_tracking_error_m"]) / np.array(
        direct_metrics["average_tracking_error_m"])
    assert np.all(ratio < 2.0), ratio
    # Not the sensor-delay loop: there the controller answers the delayed legs against the
    # desired sample of *its* step; over the bus it answers a status against the status's.
    delayed = simulate(build_closed_loop(_scenario(2.0, faults={"sensor_delay_steps": 1}),
                                         "finite_time_smc"))
    difference = np.abs(over.run.signals["leg_lengths"] - delayed.signals["leg_lengths"])
    assert difference.max() > 1e-7


def test_refused_messages_are_counted_and_never_displace_valid_ones():
    scenario = _scenario(0.2)
    clean = _run(scenario)
    marker = np.full(6, 777.0)
    size = len(_command(0, np.zeros(6)))

    def raw(forces, k, *, mode=MODE_RUN):  # the generated class: no session, no tag
        message = lcmt_gsp_command()
        message.utime, message.status_sequence = utime_of(k, H), k
        message.leg_forces, message.mode = list(forces), mode
        message.session, message.controller_id = SESSION, OWNER
        message.auth = bytes(32)
        return message.encode()

    def garbage(k, lcm):  # every kind of refusal, before and after the controller's answer
        lcm.Publish(COMMAND_CHANNEL, raw([np.nan] * 6, k))  # non-finite forces
        lcm.Publish(COMMAND_CHANNEL, raw(marker, k)[:-2])  # cut
        lcm.Publish(COMMAND_CHANNEL, b"\x00" * size)  # another type
        lcm.Publish(COMMAND_CHANNEL, raw(marker, k, mode=7))  # unknown mode
        lcm.Publish(COMMAND_CHANNEL, _command(k, marker, session=SESSION + 1))  # session
        lcm.Publish(COMMAND_CHANNEL, _command(k, marker, utime=2 ** 62))  # utime not k's
        lcm.Publish(COMMAND_CHANNEL, _command(k + 5, marker))  # a status not yet sent
        if k > 2:
            lcm.Publish(COMMAND_CHANNEL, _command(k - 2, marker))  # older than chosen

    noisy = _run(scenario, before_answer=garbage, after_answer=garbage)
    # Before, after or between valid answers: the run is the clean run to the last bit.
    np.testing.assert_array_equal(noisy.run.signals["plant_state"],
                                  clean.run.signals["plant_state"])
    forces = noisy.run.signals["leg_forces"]
    assert not np.any(np.isclose(forces, 777.0))
    notes = noisy.station_timing.notes
    read = 2 * 200 - 2  # both hooks of cycles 1-200, less the last cycle's (never read)
    assert notes["refused_nonfinite"] == read
    assert notes["refused_malformed"] == 3 * read  # cut, another type, unknown mode
    assert notes["refused_session"] == read
    assert notes["refused_inconsistent"] == 2 * read
    assert notes["refused_stale"] == 2 * (200 - 2) - 2
    assert notes["refused_unauthenticated"] == 0  # no key on this bus: tags not checked
    bits = _bits(noisy)
    assert np.all(bits[2:] & lcmt_gsp_status.FAULT_COMMAND_REFUSED)  # from cycle 2 on
    assert not np.any(bits[1:] & lcmt_gsp_status.FAULT_HOLD)  # every valid answer applied
    assert noisy.station_timing.on_time_share == 1.0


def test_with_a_key_a_wrong_tag_is_refused_and_the_run_is_unchanged():
    scenario = _scenario(0.1)
    clean = _run(scenario, key=KEY)
    forger = secrets.token_bytes(32)

    def forge(k, lcm):  # every field right but the key
        lcm.Publish(COMMAND_CHANNEL, _command(k, np.full(6, 500.0), key=forger))
        lcm.Publish(COMMAND_CHANNEL, _command(k, np.zeros(6), mode=MODE_STOP, key=forger))

    forged = _run(scenario, key=KEY, after_answer=forge)
    np.testing.assert_array_equal(forged.run.signals["plant_state"],
                                  clean.run.signals["plant_state"])
    assert forged.station_timing.notes["refused_unauthenticated"] == 2 * (100 - 1)
    assert forged.station_timing.notes["stop_reason"] == "duration reached"
    assert forged.station_timing.notes["authenticated"]
    # Unsigned commands on a keyed bus are refused alike.
    unsigned = _run(scenario, key=KEY, after_answer=lambda k, lcm: lcm.Publish(
        COMMAND_CHANNEL, _command(k, np.full(6, 500.0))))
    np.testing.assert_array_equal(unsigned.run.signals["plant_state"],
                                  clean.run.signals["plant_state"])


def test_a_future_utime_never_extends_a_command_past_its_expiry():
    # The attack: 200 N on every leg with utime = 2**62, then silence. The station counts
    # expiry on its own cycles, and a utime that is not the answered status's is refused.
    scenario = _scenario(0.2)
    quiet_from = 100

    def attacker(k, lcm):
        if k == quiet_from:
            lcm.Publish(COMMAND_CHANNEL, _command(k, np.full(6, 200.0), utime=2 ** 62))
        return k < quiet_from

    run = _run(scenario, before_answer=attacker)
    assert run.station_timing.notes["refused_inconsistent"] == 1
    forces = run.run.signals["leg_forces"]
    assert not np.any(np.all(forces == 200.0, axis=1))
    bits = _bits(run)
    expire = round(scenario.hardware.command_expire / H)
    held = np.flatnonzero(bits & lcmt_gsp_status.FAULT_COMMAND_EXPIRED)
    # The last valid command answered status 99: applied in cycles 100 ... 99 + expire.
    assert held[0] == quiet_from - 1 + expire + 1
    assert np.all(bits[held[0]:] & lcmt_gsp_status.FAULT_HOLD)
    assert run.station_timing.notes["status"].startswith("held: no valid command from t =")


def test_one_controller_per_session():
    scenario = _scenario(0.8, hardware={"controller_release": 0.2})
    clean = _run(scenario)
    second = np.full(6, 321.0)

    def rival(k, lcm):  # a second controller, right session, answering every status
        lcm.Publish(COMMAND_CHANNEL, _command(k, second, controller=OTHER))

    contested = _run(scenario, after_answer=rival)
    np.testing.assert_array_equal(contested.run.signals["plant_state"],
                                  clean.run.signals["plant_state"])
    notes = contested.station_timing.notes
    assert notes["refused_other_controller"] == 800 - 1  # the last cycle's is never read
    assert notes["other_controllers"] == [f"{OTHER:016x}"]
    assert notes["controllers"] == [f"{OWNER:016x}"]
    assert np.all(_bits(contested)[2:] & lcmt_gsp_status.FAULT_OTHER_CONTROLLER)
    assert notes["status"] == "ok"

    # The owner goes silent at 300: after controller_release (0.2 s) the rival takes over.
    takeover = _run(scenario, before_answer=lambda k, lcm: k < 300, after_answer=rival)
    forces = takeover.run.signals["leg_forces"]
    release = round(0.2 / H)
    rival_rows = np.flatnonzero(np.all(forces == 321.0, axis=1))
    assert rival_rows.size and rival_rows[0] > 299 + release
    assert rival_rows[0] <= 300 + release + 1  # its answer read at the release
    assert takeover.station_timing.notes["controllers"] == [f"{OWNER:016x}", f"{OTHER:016x}"]

    # A hold releases the session at once.
    def handover(k, lcm):
        if k == 300:
            lcm.Publish(COMMAND_CHANNEL, _command(k, np.zeros(6), mode=MODE_HOLD))
        return k < 300

    handed = _run(scenario, before_answer=handover, after_answer=lambda k, lcm: k > 300 and
                  rival(k, lcm))
    rival_rows = np.flatnonzero(np.all(handed.run.signals["leg_forces"] == 321.0, axis=1))
    assert rival_rows[0] == 302  # its answer to status 301, at cycle 302


def test_a_flood_is_dropped_undecoded_beyond_the_rate_limit():
    scenario = _scenario(0.1, hardware={"max_command_rate": 8})
    clean = _run(scenario)
    junk = b"\x01" * 40

    def flood(k, lcm):
        for _ in range(30):
            lcm.Publish(COMMAND_CHANNEL, junk)

    # After the answer: the valid one came first in the cycle and is read; the rest beyond
    # eight are dropped and counted.
    late = _run(scenario, after_answer=flood)
    np.testing.assert_array_equal(late.run.signals["plant_state"],
                                  clean.run.signals["plant_state"])
    notes = late.station_timing.notes
    assert notes["dropped_over_rate"] >= 100 * (30 - 8)
    assert notes["refused_malformed"] <= 101 * 8
    # A message past the budget is dropped as it arrives, whatever it is: here the owner's
    # own hold after the junk is never decoded, and the run goes on; with a budget that
    # holds it, it is applied.
    def flood_then_hold(k, lcm):
        flood(k, lcm)
        if k == 50:
            lcm.Publish(COMMAND_CHANNEL, _command(k, np.zeros(6), mode=MODE_HOLD))

    dropped = _run(scenario, after_answer=flood_then_hold)
    assert not np.any(_bits(dropped) & lcmt_gsp_status.FAULT_HOLD_COMMANDED)
    roomy = _run(_scenario(0.1, hardware={"max_command_rate": 40}), after_answer=flood_then_hold)
    assert _bits(roomy)[51] & lcmt_gsp_status.FAULT_HOLD_COMMANDED
    assert roomy.station_timing.notes["dropped_over_rate"] == 0


class _Forcing:
    """A rogue owner: from ``start`` on, answers each status with ``forces`` itself (the
    controller is silenced)."""

    def __init__(self, start, forces, *, then=None):
        self.start, self.forces, self.then = start, np.asarray(forces, float), then or {}

    def __call__(self, k, lcm):
        if k < self.start:
            return None
        mode, forces = self.then.get(k, (MODE_RUN, self.forces))
        lcm.Publish(COMMAND_CHANNEL, _command(k, forces, mode=mode))
        return False


def test_the_envelope_clamps_forces_and_a_runaway_is_a_protective_stop():
    scenario = _scenario(0.6)
    # 5000 N on every leg (the effort limit is 2000 N): clamped, and the legs' run-away
    # velocity trips a protective stop; the hold brakes; nothing diverges.
    rogue = _Forcing(100, np.full(6, 5000.0))
    run = _run(scenario, before_answer=rogue)
    assert run.run.status == "ok"
    bits = _bits(run)
    clamped = np.flatnonzero(bits & lcmt_gsp_status.FAULT_FORCE_CLAMPED)
    assert clamped.size and clamped[0] == 101
    forces = run.run.signals["leg_forces"]
    assert np.abs(forces).max() <= 2000.0
    stopped = np.flatnonzero(bits & lcmt_gsp_status.FAULT_PROTECTIVE_STOP)
    assert stopped.size and stopped[0] < 110
    assert np.all(bits[stopped[0]:] & lcmt_gsp_status.FAULT_HOLD)  # kept: not re-armed
    _, signals = run_metrics(run.run)
    low, high = run.run.loop.geometry.stroke_limits
    legs = signals["leg_lengths"]
    assert legs.min() > low and legs.max() < high  # braked inside the stroke
    speed = np.abs(signals["leg_velocities"][stopped[0] + 100:])
    assert speed.max() < 0.05  # and held
    assert run.station_timing.notes["protective_stops"] == 1
    assert run.station_timing.notes["status"].startswith("held: protective stop from t =")


def test_a_protective_stop_is_re_armed_by_hold_then_run():
    scenario = _scenario(0.5, hardware={"velocity_limit": 0.05})
    # The controller's own answers are fine, but the velocity limit trips at the start of
    # Case 2's motion; the owner re-arms (hold, then run) with slower commands.
    rearm = {200: (MODE_HOLD, np.zeros(6)), 210: (MODE_RUN, np.zeros(6))}
    run = _run(scenario, before_answer=_Forcing(200, np.zeros(6), then=rearm))
    stopped = _column(run, "protective_stop")
    first = np.flatnonzero(stopped)[0]
    assert first < 200
    assert np.all(stopped[first:201])
    bits = _bits(run)
    assert not stopped[212]  # re-armed by the run command answering status 210
    assert not bits[212] & lcmt_gsp_status.FAULT_HOLD or bits[212] & (
        lcmt_gsp_status.FAULT_PROTECTIVE_STOP)
    # a run command without the hold first does not re-arm
    no_hold = _run(scenario, before_answer=_Forcing(200, np.zeros(6)))
    assert np.all(_column(no_hold, "protective_stop")[first:])
    # The hold of a re-arm does not release the session: a rival answering right after it
    # is refused, and the owner's run re-arms.
    def owner(k, lcm):  # hold at 200, silent (within controller_release), run from 210
        if k == 200 or k >= 210:
            mode = MODE_HOLD if k == 200 else MODE_RUN
            lcm.Publish(COMMAND_CHANNEL, _command(k, np.zeros(6), mode=mode))
        return k < 200

    contested = _run(scenario, before_answer=owner,
                     after_answer=lambda k, lcm: 200 <= k <= 215 and lcm.Publish(
                         COMMAND_CHANNEL, _command(k, np.full(6, 321.0), controller=OTHER)))
    assert contested.station_timing.notes["controllers"] == [f"{OWNER:016x}"]
    assert contested.station_timing.notes["refused_other_controller"] == 16
    assert not _column(contested, "protective_stop")[212]


def test_a_plant_driven_to_diverge_ends_the_over_lcm_run_in_one_line(tmp_path, capsys):
    from gsp_drake.cli import main

    # The envelope off (no velocity limit, no margin): the station applies what it is told
    # and the plant diverges; the run ends with its files and one line.
    text = json.dumps({"duration": 0.5, "hardware": {"velocity_limit": 99.0,
                                                     "stroke_margin": 0.0}})
    status = main(["simulate", "--scenario", "complex_trajectory", "--controller",
                   "tests.rogue_controllers:Runaway", "--over-lcm", "--out", str(tmp_path),
                   "--scenario-text", text])
    err = capsys.readouterr().err
    assert status == 1, err
    assert "Traceback" not in err
    assert len(err.strip().splitlines()) == 1
    assert "diverged at t =" in err
    written = json.loads(next(tmp_path.glob("complex_trajectory_*.json")).read_text())
    assert written["status"] == "diverged"


def test_the_controller_answers_only_its_own_station():
    scenario = _scenario(0.05)
    node = ControllerNode(scenario, make_controller("pd"),
                          lcm=_NullBus(), realtime=False, key=KEY)
    geometry = scenario.load_geometry()
    legs = tuple(geometry.home_leg_lengths - geometry.leg_reading_offsets)

    def status(k, *, key=KEY, session=SESSION, bits=0, lengths=legs):
        return encode_status(utime=utime_of(k, H), sequence=k, session=session,
                             leg_lengths=lengths, leg_velocities=(0.0,) * 6,
                             drive_currents=(0.0,) * 6, fault_bits=bits, cycle_count=k,
                             key=key)

    assert node.handle(status(0), 0.0) == 1  # joins the session
    assert node.handle(status(1, key=secrets.token_bytes(32)), 0.0) == 0
    assert node.handle(status(1, key=None), 0.0) == 0  # unsigned
    assert node.handle(status(1, session=SESSION + 1), 0.0) == 0
    assert node.handle(status(5), 0.0) == 0  # more than one sequence ahead
    stop = lcmt_gsp_status.FAULT_STOPPING
    assert node.handle(status(1, key=secrets.token_bytes(32), bits=stop), 0.0) == 0
    assert not node.station_stopping  # a forged stop is not honoured
    assert node.handle(status(1), 0.0) == 1
    assert node.counts["refused_unauthenticated"] == 3
    assert node.counts["refused_session"] == 1
    assert node.counts["refused_ahead"] == 1
    assert node.handle(status(2, bits=stop), 0.0) == 0
    assert node.station_stopping  # the station's own stop is
    assert len(node.lcm.published) == 2  # two commands, both answers to the station


class _NullBus:
    """A bus that keeps what is published (the node's commands)."""

    def __init__(self):
        self.published = []

    def subscribe(self, channel, handler):
        pass

    def publish(self, channel, data):
        self.published.append((channel, data))

    def handle(self, timeout_ms=0):
        return 0


def test_a_silent_controller_leaves_the_platform_held_where_it_was():
    scenario = _scenario(0.6)
    quiet_from = 300

    run = simulate_over_lcm(scenario, make_controller("finite_time_smc"),
                            before_answer=lambda k, lcm: k < quiet_from)
    link = run.run.signals["link_status"]
    bits = link[:, LINK_STATUS.index("fault_bits")].astype(int)
    held = np.flatnonzero(bits & lcmt_gsp_status.FAULT_HOLD)
    held = held[held > 10]
    expire_steps = round(scenario.hardware.command_expire / H)
    # The last command answered status 299 (applied from step 300): it expires 5 ms later.
    assert held[0] == quiet_from - 1 + expire_steps + 1
    assert np.all(bits[held[0]:] & lcmt_gsp_status.FAULT_COMMAND_EXPIRED)
    _, signals = run_metrics(run.run)
    p = signals["true_position"]
    speed = np.linalg.norm(p[quiet_from] - p[quiet_from - 1]) / H
    assert speed > 0.1  # it was moving when its controller went silent
    # Held where it was when the hold began (before: 5 ms under the last command, by spec).
    # The bound is 1 mm; the inertia-shaped hold brakes within 0.2 mm here
    # (scripts/hold_study.py), so a hold that lost its shaping fails this.
    drift = np.linalg.norm(p[held[0]:] - p[held[0]], axis=1)
    assert drift.max() < 0.5e-3, drift.max()
    assert drift[-1] < 0.3e-3
    coasted = np.linalg.norm(p[held[0]] - p[quiet_from])
    assert coasted < 2.5 * speed * scenario.hardware.command_expire
    assert run.station_timing.missed == len(scenario_steps(scenario)) - held[0]


def scenario_steps(scenario):
    return range(int(round(scenario.duration / scenario.time_step)) + 1)


def test_hold_and_stop_commands():
    scenario = _scenario(0.4)

    def operator(k, lcm):  # the owner holds, pauses, and stops the station
        if k == 150:
            lcm.Publish(COMMAND_CHANNEL, _command(k, np.zeros(6), mode=MODE_HOLD))
            return False
        if 150 < k < 250:
            return False
        if k == 300:
            lcm.Publish(COMMAND_CHANNEL, _command(k, np.zeros(6), mode=MODE_STOP))
            return False
        return None

    run = _run(scenario, before_answer=operator)
    bits = _bits(run)
    assert bits[151] & lcmt_gsp_status.FAULT_HOLD_COMMANDED
    assert bits[151] & lcmt_gsp_status.FAULT_HOLD
    assert run.station_timing.notes["stop_reason"] == "a stop command"
    assert run.run.signals["time"][-1] < 0.31
    assert run.station_timing.notes["status"] == "ok"  # the owner's hold and stop: no fault


def test_simulate_over_lcm_command(tmp_path, capsys):
    from gsp_drake.cli import main

    status = main(["simulate", "--scenario", "complex_trajectory", "--controller", "pd",
                   "--over-lcm", "--out", str(tmp_path), "--scenario-text", "{duration: 0.3}"])
    assert status == 0, capsys.readouterr().err
    timing = json.loads((tmp_path / "timing.json").read_text())
    assert {"latency_p50_s", "latency_p99_s", "latency_max_s", "cycles", "late", "missed",
            "on_time_share"} <= set(timing)
    assert timing["cycles"] == 301
    metrics = json.loads((tmp_path / "complex_trajectory_pd.json").read_text())
    assert metrics["status"] == "ok"
    assert metrics["link"]["station"]["on_time_share"] == 1.0
    assert main(["simulate", "--scenario", "complex_trajectory", "--controller", "pd",
                 "--over-lcm", "--meshcat", "--out", str(tmp_path)]) == 2


@pytest.mark.parametrize("hardware, field", [
    ({"hold_frequency": 0.0}, "hardware.hold_frequency"),
    ({"hold_frequency": 1e4}, "hardware.hold_frequency"),  # past the sampled loop's reach
    ({"hold_damping_ratio": -1.0}, "hardware.hold_damping_ratio"),
    ({"hold_integral": 800.0}, "hardware.hold_integral"),  # >= 2 zeta w: unstable
    ({"hold_damping_ratio": 0.0}, "hardware.hold_integral"),  # an integral, no damping
])
def test_bad_hold_gains_are_refused_by_name(hardware, field):
    with pytest.raises(ValueError, match=field):
        _scenario(0.1, hardware=hardware)


def test_the_hold_needs_a_positive_definite_inertia():
    bad = np.eye(6)
    bad[0, 0] = -1.0
    with pytest.raises(ValueError, match="hold_inertia"):
        GateParameters(period=H, command_expire=0.005, hold_inertia=bad, hold_frequency=400.0,
                       stroke_limits=(1.0, 1.5))
