"""The station and the controller over LCM in one process (memq://, in lockstep): the same code
as ``gsp-drake hardware-sim`` and ``gsp-drake control``, checked against the direct closed
loop, and what the station does with bad, stale, late or missing commands."""

import json

import numpy as np
import pytest

from gsp_drake.control.registry import make_controller
from gsp_drake.hardware.over_lcm import simulate_over_lcm
from gsp_drake.lcmtypes import lcmt_gsp_command, lcmt_gsp_status
from gsp_drake.simulation.closed_loop import build_closed_loop, simulate
from gsp_drake.simulation.lcm_link import (
    COMMAND_CHANNEL,
    LINK_STATUS,
    MODE_HOLD,
    MODE_STOP,
    CommandGate,
    encode_command,
    with_actuation_delay,
)
from gsp_drake.simulation.scenarios import load_scenario
from gsp_drake.study import cases

H = 1e-3


def _scenario(duration, **overlay):
    text = json.dumps({"duration": duration, **overlay})
    return load_scenario("complex_trajectory", overlay=text)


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
    over_metrics, _ = cases.run_metrics(over.run)
    direct_metrics, _ = cases.run_metrics(direct)
    ratio = np.array(over_metrics["average_tracking_error_m"]) / np.array(
        direct_metrics["average_tracking_error_m"])
    assert np.all(ratio < 2.0), ratio
    # Not the sensor-delay loop: there the controller answers the delayed legs against the
    # desired sample of *its* step; over the bus it answers a status against the status's.
    delayed = simulate(build_closed_loop(_scenario(2.0, faults={"sensor_delay_steps": 1}),
                                         "finite_time_smc"))
    difference = np.abs(over.run.signals["leg_lengths"] - delayed.signals["leg_lengths"])
    assert difference.max() > 1e-7


def test_bad_messages_are_counted_and_never_applied():
    scenario = _scenario(0.2)
    clean = simulate_over_lcm(scenario, make_controller("pd"))
    marker = np.full(6, 777.0)
    status_size = len(lcmt_gsp_status().encode())

    def raw(forces, sequence, mode=0):
        message = lcmt_gsp_command()
        message.utime, message.status_sequence = int(sequence * 1000), sequence
        message.leg_forces, message.mode = list(forces), mode
        return message.encode()

    def before_answer(k, lcm):  # arrive before the controller's answer: never the newest
        lcm.Publish(COMMAND_CHANNEL, raw([np.nan] * 6, k))
        lcm.Publish(COMMAND_CHANNEL, raw(marker, k)[:-2])
        lcm.Publish(COMMAND_CHANNEL, b"\x00" * status_size)

    noisy = simulate_over_lcm(scenario, make_controller("pd"), before_answer=before_answer)
    np.testing.assert_array_equal(noisy.run.signals["plant_state"],
                                  clean.run.signals["plant_state"])
    assert noisy.station_timing.notes["commands_refused_on_bus"] == {
        "another type": 200, "malformed": 200, "non-finite forces": 200}

    # After the controller's answer: the newest on the channel when the station reads it.
    bad = {20: raw([np.nan] * 6, 20), 40: raw(marker, 40)[:-1], 60: raw(marker, 55),
           80: raw(marker, 95), 100: lcmt_gsp_status().encode()}

    def after_answer(k, lcm):
        if k in bad:
            lcm.Publish(COMMAND_CHANNEL, bad[k])

    late = simulate_over_lcm(scenario, make_controller("pd"), after_answer=after_answer)
    forces = late.run.signals["leg_forces"]
    assert np.all(np.isfinite(forces))
    assert not np.any(np.isclose(forces, 777.0).all(axis=1))
    counts = late.station_timing.notes
    assert counts["refused_nonfinite"] == 1
    assert counts["refused_malformed"] == 2  # cut, and a status on the command channel
    assert counts["refused_stale"] == 2  # older than the last applied; not yet sent
    link = late.run.signals["link_status"]
    bits = link[:, LINK_STATUS.index("fault_bits")].astype(int)
    refused = np.flatnonzero(bits & lcmt_gsp_status.FAULT_COMMAND_REFUSED)
    assert set(refused) == {k + 1 for k in bad}
    # At those steps the station kept the newest valid command: the answer of a step before.
    applied = link[:, LINK_STATUS.index("applied_sequence")]
    for k in bad:
        assert applied[k + 1] == k - 1 and applied[k + 2] == k + 1
    assert not np.any(bits[1:] & lcmt_gsp_status.FAULT_HOLD)  # still fresh: no hold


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
    _, signals = cases.run_metrics(run.run)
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
    sent = {}

    def operator(k, lcm):
        if k == 150:  # the operator holds: the controller's next answers are newer, so ...
            sent["hold"] = True
            lcm.Publish(COMMAND_CHANNEL, encode_command(
                utime=k * 1000, status_sequence=k, leg_forces=np.zeros(6), mode=MODE_HOLD))
            return False  # ... the controller pauses while the operator holds
        if 150 < k < 250:
            return False
        if k == 300:
            lcm.Publish(COMMAND_CHANNEL, encode_command(
                utime=k * 1000, status_sequence=k, leg_forces=np.zeros(6), mode=MODE_STOP))
            return False
        return None

    run = simulate_over_lcm(scenario, make_controller("pd"), before_answer=operator)
    bits = run.run.signals["link_status"][:, LINK_STATUS.index("fault_bits")].astype(int)
    assert bits[152] & lcmt_gsp_status.FAULT_HOLD_COMMANDED
    assert bits[152] & lcmt_gsp_status.FAULT_HOLD
    assert run.station_timing.notes["stop_reason"] == "a stop command"
    assert run.run.signals["time"][-1] < 0.31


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
        CommandGate(period=H, command_expire=0.005, hold_inertia=bad, hold_frequency=400.0)
