"""Faults as scenario fields, on Simulator outputs; each kind of fault a dataclass owning its
checks and its part of the station."""

import dataclasses

import numpy as np
import pytest

from gsp_drake.metrics import run_metrics
from gsp_drake.simulation import build_closed_loop, load_scenario, simulate
from gsp_drake.station import faults_config as fault_kinds
from gsp_drake.station.faults import ActuationFault, SensorFault
from gsp_drake.station.faults_config import FaultsConfig


def _scenario(duration=0.6, **faults):
    scenario = load_scenario("complex_trajectory")
    scenario.duration = duration
    for key, value in faults.items():
        setattr(scenario.faults, key, value)
    return scenario.validate()


def _final_error(run):
    s = run.signals
    return np.abs(s["leg_lengths"] - s["desired_leg_lengths"])[-200:].mean()


@pytest.mark.parametrize("controller", ["linear_smc", "finite_time_smc"])
def test_noise_raises_the_error_and_the_seed_fixes_the_run(controller):
    clean = simulate(build_closed_loop(_scenario(), controller))
    noisy = {std: simulate(build_closed_loop(_scenario(sensor_noise_std=std), controller))
             for std in (1e-5, 1e-3)}
    errors = [_final_error(clean)] + [_final_error(noisy[s]) for s in (1e-5, 1e-3)]
    assert errors[0] < errors[2] and errors[1] < errors[2], errors
    assert errors[2] > 3 * errors[0]  # millimetre noise: several times the clean error
    # What the controller saw is the truth plus the noise; the same seed, the same run.
    s = noisy[1e-3].signals
    deviation = s["measured_leg_lengths"] - s["leg_lengths"]
    assert 0.7e-3 < deviation[1:].std() < 1.3e-3
    again = simulate(build_closed_loop(_scenario(sensor_noise_std=1e-3), controller))
    np.testing.assert_array_equal(again.signals["leg_forces"], s["leg_forces"])
    seeded = _scenario(sensor_noise_std=1e-3)
    seeded.random_seed = 5  # the scenario's one seed, through Drake's RandomGenerator
    other = simulate(build_closed_loop(seeded, controller))
    assert np.abs(other.signals["leg_forces"] - s["leg_forces"]).max() > 1e-3
    # The seed is in the Context: one Diagram, the run of another seed, the same again.
    loop = build_closed_loop(seeded, controller)
    np.testing.assert_array_equal(simulate(loop).signals["leg_forces"],
                                  other.signals["leg_forces"])
    np.testing.assert_array_equal(simulate(loop).signals["leg_forces"],
                                  other.signals["leg_forces"])


def test_quantization_and_delay_of_what_the_controller_sees():
    run = simulate(build_closed_loop(_scenario(0.3, sensor_resolution=1e-4,
                                               sensor_delay_steps=3), "pd"))
    s = run.signals
    measured = s["measured_leg_lengths"]
    np.testing.assert_allclose(measured / 1e-4, np.round(measured / 1e-4), atol=1e-6)
    # Three steps late: the measurement at step k is the quantized truth of step k - 3 (of
    # step 0 before that: the platform rested there).
    truth = 1e-4 * np.round(s["leg_lengths"] / 1e-4)
    np.testing.assert_allclose(measured[3:], truth[:-3], atol=1e-12)
    np.testing.assert_allclose(measured[:3], np.tile(truth[0], (3, 1)), atol=1e-12)


def test_a_failed_legs_force_is_zero_and_saturation_clips():
    run = simulate(build_closed_loop(_scenario(0.5, failed_leg=2, failed_time=0.25,
                                               force_saturation=15.0), "finite_time_smc"))
    s = run.signals
    applied, commanded = s["applied_leg_forces"], s["leg_forces"]
    after = s["time"] >= 0.25
    assert np.all(applied[after, 1] == 0.0) and np.any(applied[~after, 1] != 0.0)
    assert np.abs(commanded[after, 1]).max() > 1.0  # the controller still asks for it
    assert np.abs(applied).max() <= 15.0 and np.abs(commanded).max() > 15.0
    assert run.status == "ok"


def test_a_stuck_sensor_holds_and_a_dropped_one_stops_the_run_by_name():
    stuck = simulate(build_closed_loop(_scenario(0.4, stuck_leg=4, stuck_time=0.2), "pd"))
    s = stuck.signals
    after = s["time"] >= 0.2
    assert np.all(s["measured_leg_lengths"][after, 3] == s["measured_leg_lengths"][after][0, 3])
    assert np.ptp(s["leg_lengths"][after, 3]) > 1e-4  # the leg itself moves on
    for controller in ("pd", "finite_time_smc"):
        dropped = simulate(build_closed_loop(_scenario(0.4, dropped_leg=1, dropped_time=0.1),
                                             controller))
        assert dropped.status == "diverged"
        assert dropped.failure.signal in ("leg_forces", "pose_estimate")
        assert dropped.failure.time == pytest.approx(0.1, abs=1.5e-3)
        metrics, _ = run_metrics(dropped)
        assert "average_tracking_error_m" not in metrics  # no metrics for a stopped run
        assert np.all(np.isfinite(dropped.signals["leg_forces"]))


@pytest.mark.parametrize("fields, message", [
    (dict(stuck_leg=7, stuck_time=0.1), "faults.stuck_leg = 7: must be a leg number 1-6"),
    (dict(failed_leg=2), "faults.failed_leg = 2: needs faults.failed_time"),
    (dict(sensor_noise_std=-1.0), r"faults.sensor_noise_std = -1.0: must be in \[0, 0.1\]"),
    (dict(sensor_delay_steps=2.5), "faults.sensor_delay_steps = 2.5: must be an integer"),
    (dict(force_saturation=0.0), "faults.force_saturation = 0.0: must be > 0"),
    (dict(dropped_leg=1, dropped_time=9.0), r"faults.dropped_time = 9.0: must be in \[0"),
])
def test_bad_fault_fields_are_refused_by_name(fields, message):
    with pytest.raises(ValueError, match=message):
        _scenario(**fields)


def test_each_fault_is_a_dataclass_of_its_kind_in_the_stations_order():
    config = FaultsConfig(sensor_noise_std=1e-4, sensor_resolution=1e-5, sensor_delay_steps=2,
                          stuck_leg=3, stuck_time=0.1, dropped_leg=4, dropped_time=0.2,
                          force_saturation=50.0, failed_leg=5, failed_time=0.3)
    assert config.validate(duration=1.0).kinds() == [
        fault_kinds.SensorNoiseFault(1e-4), fault_kinds.QuantizationFault(1e-5),
        fault_kinds.SensorDelayFault(2), fault_kinds.StuckSensorFault(3, 0.1),
        fault_kinds.DroppedSensorFault(4, 0.2), fault_kinds.ForceSaturationFault(50.0),
        fault_kinds.FailedLegFault(5, 0.3)]
    assert FaultsConfig().kinds() == []
    # Each kind names the fields of `faults:` it owns; together they are the section.
    owned = [name for kind in fault_kinds.FAULT_KINDS for name in kind.fields]
    assert sorted(owned) == sorted(f.name for f in dataclasses.fields(FaultsConfig))


@dataclasses.dataclass(frozen=True)
class _LegOneBias(SensorFault):
    """A toy sensor fault, added as a new kind would be: leg 1 reads 1 mm long."""

    @staticmethod
    def check(config, *, duration):
        if config.force_saturation == 1.0:
            raise ValueError("faults.bias: not with a 1 N saturation")

    @staticmethod
    def active(config):
        return True

    @classmethod
    def from_config(cls, config):
        return cls()

    def measure(self, r, step):
        r = r.copy()
        r[0] += 1e-3
        return r


@dataclasses.dataclass(frozen=True)
class _HalfForces(ActuationFault):
    """A toy actuation fault: every leg delivers half its force."""

    check = staticmethod(_LegOneBias.check)
    active = staticmethod(_LegOneBias.active)
    from_config = classmethod(lambda cls, config: cls())

    def add(self, builder):
        from pydrake.systems.primitives import Gain

        half = builder.AddNamedSystem("half_forces", Gain(0.5, 6))
        return half.get_input_port(), half.get_output_port()


def test_a_new_kind_of_fault_needs_its_class_and_its_entry_only(monkeypatch):
    # The station, the checks and the sensor-fault system take whatever FAULT_KINDS holds.
    monkeypatch.setattr(fault_kinds, "FAULT_KINDS",
                        (*fault_kinds.FAULT_KINDS, _LegOneBias, _HalfForces))
    with pytest.raises(ValueError, match="scenario complex_trajectory: faults.bias: not with"):
        _scenario(force_saturation=1.0)
    run = simulate(build_closed_loop(_scenario(0.1, force_saturation=40.0), "pd"))
    s = run.signals
    assert run.status == "ok"
    np.testing.assert_allclose(s["measured_leg_lengths"][:, 0] - s["leg_lengths"][:, 0],
                               1e-3, atol=1e-12)
    np.testing.assert_array_equal(s["measured_leg_lengths"][:, 1:], s["leg_lengths"][:, 1:])
    # The saturation (the registry's order: before the new kind), then the halving.
    np.testing.assert_array_equal(s["applied_leg_forces"],
                                  0.5 * np.clip(s["leg_forces"], -40.0, 40.0))
