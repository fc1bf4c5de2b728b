"""One Scenario file for the whole run, the platform as a station behind a port boundary, the
Context's values in one place, and electric drives in the loop (issue 16)."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from pydrake.systems.primitives import Gain, LogVectorOutput

from gsp_drake.cli import main
from gsp_drake.metrics import run_metrics
from gsp_drake.model import plant as plant_module
from gsp_drake.simulation import build_closed_loop, load_scenario, simulate
from gsp_drake.simulation.closed_loop import holds_in_context
from gsp_drake.station.drives.base import joint_actuators
from gsp_drake.station.drives.electric import ElectricDrive
from gsp_drake.station.drives.ideal import IdealDrive

SCENARIO = """base: complex_trajectory
geometry: table1
controller: {name: finite_time_smc, parameters: {d0: 96.0}}
random_seed: 7
drives: {kind: electric}
faults: {sensor_noise_std: 1.0e-5}
duration: 0.3
"""


def _cli(tmp_path, *argv):
    script = Path(sys.executable).with_name("gsp-drake")
    return subprocess.run([str(script), *argv], capture_output=True, text=True, cwd=tmp_path,
                          timeout=600)


def test_one_scenario_file_runs_the_whole_run_and_its_seed_reproduces_it(tmp_path):
    (tmp_path / "mine.yaml").write_text(SCENARIO)
    done = _cli(tmp_path, "simulate", "--scenario", "mine.yaml", "--out", "a")
    assert done.returncode == 0, done.stderr
    metrics = json.loads((tmp_path / "a" / "mine_finite_time_smc.json").read_text())
    assert metrics["status"] == "ok" and "current_limited" in metrics["events"]
    again = _cli(tmp_path, "simulate", "--scenario", "mine.yaml", "--out", "b")
    assert again.returncode == 0, again.stderr
    other = _cli(tmp_path, "simulate", "--scenario", "mine.yaml", "--scenario-text",
                 "{random_seed: 8}", "--out", "c")
    assert other.returncode == 0, other.stderr
    runs = [np.load(tmp_path / d / "mine_finite_time_smc.npz") for d in "abc"]
    np.testing.assert_array_equal(runs[0]["leg_forces"], runs[1]["leg_forces"])
    np.testing.assert_array_equal(runs[0]["measured_leg_lengths"],
                                  runs[1]["measured_leg_lengths"])
    assert np.abs(runs[0]["measured_leg_lengths"] - runs[2]["measured_leg_lengths"]).max() \
        > 1e-6
    # What the file says reached the run: the base's trajectory, d0, the drives' currents.
    assert "drive_currents" in runs[0] and np.abs(runs[0]["drive_currents"]).max() > 0


def test_a_scenario_overrides_only_what_it_writes(tmp_path):
    (tmp_path / "case3.yaml").write_text("base: complex_trajectory\ndisturbance:\n"
                                         "  step_time: 1.0\n  step_force: [0.0, 0.0, 100.0]\n"
                                         "  step_torque: [0.0, 0.0, 10.0]\n")
    derived = load_scenario(tmp_path / "case3.yaml")
    shipped = load_scenario("disturbance_step")
    assert derived.trajectory == shipped.trajectory
    assert derived.disturbance == shipped.disturbance  # the base's force kept, the step added
    assert derived.name == "case3"


@pytest.mark.parametrize("text, message", [
    ("base: loop.yaml\n", "its base chain comes back to itself"),
    ("plant_config: {time_step: 0.002}\n", "plant_config.time_step = 0.002: must equal "
                                           "time_step"),
    ("faults: {sensor_noise_seed: 3}\n", "faults.sensor_noise_seed is replaced by random_seed"),
    ("drives: {kind: hydraulic}\n", "drives.kind"),
    ("controller: {name: mpc}\n", "unknown controller 'mpc'"),
    ("geometry: nowhere.yaml\n", "geometry"),
])
def test_bad_scenario_fields_are_refused_by_name(tmp_path, capsys, text, message):
    (tmp_path / "loop.yaml").write_text(text)
    assert main(["simulate", "--scenario", str(tmp_path / "loop.yaml"), "--out",
                 str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and message in err, err


def test_simulate_takes_a_geometry_file(tmp_path, capsys, other_geometry):
    import yaml

    (tmp_path / "g.yaml").write_text(yaml.safe_dump(other_geometry.to_dict()))
    (tmp_path / "s.yaml").write_text("base: vertical_lift\nduration: 0.1\n")
    assert main(["simulate", "--scenario", str(tmp_path / "s.yaml"), "--geometry",
                 str(tmp_path / "g.yaml"), "--controller", "pd", "--out",
                 str(tmp_path / "out")]) == 0
    run = np.load(tmp_path / "out" / "s_pd.npz")
    np.testing.assert_allclose(run["leg_lengths"][0], other_geometry.home_leg_lengths,
                               atol=1e-9)


def test_a_table1_run_loads_the_shipped_sdf(monkeypatch):
    def generated(*_):
        raise AssertionError("a Table 1 run generated an SDF")

    monkeypatch.setattr(plant_module, "make_sdf", generated)
    scenario = load_scenario("complex_trajectory")
    scenario.duration = 0.05
    loop = build_closed_loop(scenario, "pd")  # mass 1.2: in the Context, not in an SDF
    assert loop.mass_scale(loop.default_context()) == pytest.approx(1.2, rel=1e-15)
    assert simulate(loop).status == "ok"


def test_the_station_exports_the_boundary_a_real_platform_has():
    scenario = load_scenario("vertical_lift")
    scenario.duration = 0.05
    loop = build_closed_loop(scenario, "linear_smc")
    station = loop.station.diagram
    inputs = [station.get_input_port(k).get_name() for k in range(station.num_input_ports())]
    outputs = {station.get_output_port(k).get_name()
               for k in range(station.num_output_ports())}
    assert inputs == ["leg_force_command"]
    assert {"leg_lengths", "leg_velocities", "drive_currents", "status",
            "platform_pose_true"} <= outputs
    context = loop.default_context()
    pose = loop.station.port("platform_pose_true").Eval(
        loop.station.diagram.GetMyContextFromRoot(context))
    np.testing.assert_allclose(pose, [*loop.geometry.home_position, 1, 0, 0, 0], atol=1e-12)


def test_prebuild_puts_a_users_filter_between_controller_and_station():
    scenario = load_scenario("vertical_lift")
    scenario.duration = 0.1
    logs = {}

    def halve(builder, handles):
        gain = builder.AddSystem(Gain(0.5, 6))
        builder.Connect(handles.stack.port("leg_force_command"), gain.get_input_port())
        logs["halved"] = LogVectorOutput(gain.get_output_port(), builder, publish_period=1e-3)
        return gain.get_output_port()

    loop = build_closed_loop(scenario, "pd", prebuild=halve)
    run = simulate(loop, context := loop.default_context())
    halved = logs["halved"].FindLog(context).data().T
    np.testing.assert_allclose(halved[: len(run.signals["leg_forces"])],
                               0.5 * run.signals["leg_forces"], rtol=1e-15)


def test_apply_is_the_one_place_that_knows_what_a_context_holds():
    scenario = load_scenario("disturbance_step")
    scenario.duration = 0.2
    loop = build_closed_loop(scenario, "finite_time_smc")
    context = loop.apply(loop.default_context(), {
        "uncertainty.mass_scale": 1.5, "disturbance.force": [0.0, 0.0, 30.0],
        "controller.d0": 96.0})
    assert loop.mass_scale(context) == pytest.approx(1.5)
    assert loop.disturbance.get_config(context).force == [0.0, 0.0, 30.0]
    assert loop.controller.get_parameters(context).d0 == 96.0
    with pytest.raises(ValueError, match="time_step is not held in a Context"):
        loop.apply(context, {"time_step": 5e-4})
    assert holds_in_context("controller.kp") and not holds_in_context("drives.kind")
    # The same run as a Diagram built with those values.
    scenario.uncertainty.mass_scale = 1.5
    scenario.disturbance.force = [0.0, 0.0, 30.0]
    built = build_closed_loop(scenario, "finite_time_smc")
    built_context = built.default_context()
    built.controller.set_parameters(built_context, d0=96.0)
    np.testing.assert_allclose(simulate(loop, context).signals["leg_forces"],
                               simulate(built, built_context).signals["leg_forces"],
                               rtol=1e-9, atol=1e-9)


def _plant_inputs(station):
    """The station's subsystems that its ``leg_force_command`` input goes to, by name."""
    from pydrake.systems.framework import InputPortIndex

    locators = station.diagram.GetInputPortLocators(
        InputPortIndex(station.port("leg_force_command").get_index()))
    return [(system.get_name(), system.get_input_port(int(index)).get_name())
            for system, index in locators]


def test_electric_drives_change_the_run_and_ideal_ones_do_not():
    ideal = load_scenario("complex_trajectory", overlay="{duration: 0.3}")
    electric = load_scenario("complex_trajectory",
                             overlay="{duration: 0.3, drives: {kind: electric}}")
    ideal_loop = build_closed_loop(ideal, "linear_smc")
    ideal_context = ideal_loop.default_context()
    ideal_run = simulate(ideal_loop, ideal_context)
    a, ideal_signals = run_metrics(ideal_run)
    electric_loop = build_closed_loop(electric, "linear_smc")
    b, signals = run_metrics(simulate(electric_loop))
    assert a["status"] == b["status"] == "ok"
    # Ideal drives are the force sources themselves: the station's command goes straight
    # into the plant's actuation (an electric drive's into its current command), the plant
    # keeps its model file's rotor inertia, gear ratio and damping in the run's Context, and
    # the commanded forces are what the plant gets.
    assert isinstance(ideal_loop.station.drive, IdealDrive)
    assert isinstance(electric_loop.station.drive, ElectricDrive)
    plant = ideal_loop.gsp.plant
    assert _plant_inputs(ideal_loop.station) == [(plant.get_name(), "actuation")]
    assert _plant_inputs(electric_loop.station) == [("drive_force_to_current", "u0")]
    plant_context = plant.GetMyContextFromRoot(ideal_context)
    legs = ideal_loop.gsp.prismatic
    for joint, actuator in zip(legs, joint_actuators(plant, legs)):
        assert joint.GetDamping(plant_context) == joint.default_damping() == 0.0
        assert actuator.rotor_inertia(plant_context) == actuator.default_rotor_inertia()
        assert actuator.gear_ratio(plant_context) == actuator.default_gear_ratio()
    assert ideal_loop.station.commanded_is_applied
    assert "drive_currents" not in ideal_signals and "applied_leg_forces" not in ideal_signals
    # `{kind: ideal}` spelled out is the same run to the last bit.
    spelled = load_scenario("complex_trajectory",
                            overlay="{duration: 0.3, drives: {kind: ideal}}")
    np.testing.assert_array_equal(
        simulate(build_closed_loop(spelled, "linear_smc")).signals["plant_state"],
        ideal_run.signals["plant_state"])
    assert "current_limited" not in a["events"] and b["events"]["current_limited"] == []
    assert np.mean(b["average_tracking_error_m"]) != np.mean(a["average_tracking_error_m"])
    # The currents the drives carry are the commanded forces over the force per amp, lagged.
    params = electric_loop.station.drive.params
    currents, forces = signals["drive_currents"], signals["leg_forces"]
    assert np.abs(currents[100:]).max() < params.current_limit
    assert np.abs(currents[200] - forces[199] / params.force_per_amp).max() < \
        0.2 * np.abs(forces[199] / params.force_per_amp).max()


def test_a_calibrated_geometry_is_taken_by_the_loop_and_buys_accuracy(tmp_path, capsys):
    """From a simulated campaign to calibrated.yaml (through gsp-drake calibrate), then the
    loop: the plant is the built platform, the estimator and model the calibrated one."""
    import yaml

    from gsp_drake import GspGeometry
    from gsp_drake.calibration import model as calibration

    truth = calibration.perturbed_geometry(GspGeometry.default(), np.random.default_rng(3))
    (tmp_path / "truth.yaml").write_text(yaml.safe_dump(truth.to_dict()))
    for argv in (["calibrate", "plan", "--poses", "20", "--out", str(tmp_path / "poses.csv"),
                  "--candidates", "600"],
                 ["calibrate", "simulate", "--truth", str(tmp_path / "truth.yaml"), "--poses",
                  str(tmp_path / "poses.csv"), "--out", str(tmp_path / "meas.csv"),
                  "--pose-std", "1e-5", "--reading-std", "1e-6", "--seed", "4"],
                 ["calibrate", str(tmp_path / "meas.csv"), "--out", str(tmp_path / "cal"),
                  "--pose-std", "1e-5", "--reading-std", "1e-6"]):
        assert main(argv) == 0, capsys.readouterr().err
    calibrated = GspGeometry.from_yaml(tmp_path / "cal" / "calibrated.yaml")
    scenario = load_scenario("complex_trajectory", overlay="{duration: 0.4}")
    errors = {}
    for label, model in (("nominal", GspGeometry.default()), ("calibrated", calibrated)):
        loop = build_closed_loop(scenario, "finite_time_smc", geometry=model,
                                 plant_geometry=truth)
        metrics, _ = run_metrics(simulate(loop))
        errors[label] = metrics["max_fk_position_error_m"]
    assert errors["nominal"] > 1e-3 and errors["calibrated"] < 5e-5, errors
    # ... and the command line takes it as it takes any geometry.
    assert main(["simulate", "--scenario", "vertical_lift", "--scenario-text",
                 "{duration: 0.1}", "--geometry", str(tmp_path / "cal" / "calibrated.yaml"),
                 "--controller", "pd", "--out", str(tmp_path / "sim")]) == 0
