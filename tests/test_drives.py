"""Electric leg drives on known answers: a slider MultibodyPlant (one actuated prismatic joint,
SAP at 1 ms) for the closed forms, the real platform for "ideal changes nothing"; the drive
kinds as a typed union (``drives: {kind: ...}`` resolves to one dataclass per kind, whose
methods the station, its Context, the hold and the metrics call)."""

import dataclasses
import math

import numpy as np
import pytest
from pydrake.common.yaml import yaml_load_typed
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlantConfig
from pydrake.multibody.tree import PrismaticJoint, SpatialInertia, UnitInertia
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput, MatrixGain

from gsp_drake.errors import DivergenceError
from gsp_drake.model.plant import add_gsp
from gsp_drake.station.drives.config import (
    DEFAULT_DRIVE_PRESET,
    DRIVE_NUMBERS,
    DriveConfig,
    DriveParameters,
    drive_preset_names,
    load_drive_preset,
    resolve_drives,
)
from gsp_drake.station.drives.electric import (
    ElectricDrive,
    add_leg_drives,
    apply_leg_drive_parameters,
    current_limit_events,
    set_leg_drive_defaults,
)
from gsp_drake.station.drives.ideal import IdealDrive

H = 1e-3
G = 9.81


def _params(**changes):
    """The shipped preset with ``changes``."""
    return dataclasses.replace(resolve_drives(DriveConfig(kind="electric")).params, **changes)


def _slider_plant(builder, mass, vertical=False):
    plant, _ = AddMultibodyPlant(MultibodyPlantConfig(
        time_step=H, discrete_contact_approximation="sap"), builder)
    body = plant.AddRigidBody("slider", SpatialInertia(mass, np.zeros(3),
                                                        UnitInertia.SolidSphere(0.05)))
    joint = plant.AddJoint(PrismaticJoint("slide", plant.world_frame(), body.body_frame(),
                                          [0, 0, 1] if vertical else [1, 0, 0]))
    plant.AddJointActuator("slide_drive", joint)
    plant.mutable_gravity_field().set_gravity_vector([0.0, 0.0, -G])
    plant.Finalize()
    return plant, joint


def _slider(params, command, *, mass=1.0, vertical=False, initial_current=None,
            duration=0.3):
    """A body of ``mass`` on one actuated prismatic joint (horizontal, or along gravity's
    line when ``vertical``: gravity pulls it toward -q), its drive, a constant force command;
    runs ``duration`` s and returns (logs by name, final q, final v, plant, context)."""
    builder = DiagramBuilder()
    plant, joint = _slider_plant(builder, mass, vertical)
    drives = add_leg_drives(builder, plant, [joint], params, time_step=H,
                            moving_masses=[mass])
    source = builder.AddSystem(ConstantVectorSource([float(command)]))
    builder.Connect(source.get_output_port(), drives.leg_force_command_input)
    ports = {"applied_leg_forces": drives.applied_leg_forces_output,
             "drive_currents": drives.drive_currents_output,
             "current_limited": drives.current_limited_output,
             "plant_state": plant.get_state_output_port()}
    loggers = {k: LogVectorOutput(p, builder, publish_period=H) for k, p in ports.items()}
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    apply_leg_drive_parameters(plant, [joint], plant_context, params)
    if initial_current is not None:
        drives.set_initial_currents(context, [initial_current])
    simulator = Simulator(diagram, context)
    simulator.AdvanceTo(duration)
    logs = {k: logger.FindLog(context) for k, logger in loggers.items()}
    signals = {k: log.data().T for k, log in logs.items()}
    signals["time"] = logs["plant_state"].sample_times()
    q, v = plant.GetPositions(plant_context)[0], plant.GetVelocities(plant_context)[0]
    return signals, q, v, plant, plant_context


def test_derived_figures_are_the_closed_forms():
    p = _params()
    assert p.gear_ratio == pytest.approx(2 * math.pi / p.screw_lead, rel=1e-15)
    assert p.reflected_inertia_kg == pytest.approx(
        p.rotor_inertia * (2 * math.pi / p.screw_lead) ** 2 / p.efficiency, rel=1e-15)
    assert p.force_per_amp == pytest.approx(
        p.torque_constant * 2 * math.pi * p.efficiency / p.screw_lead, rel=1e-15)
    assert p.max_force == pytest.approx(p.force_per_amp * p.current_limit, rel=1e-15)
    assert p.current_loop_pole(H) == pytest.approx(
        math.exp(-2 * math.pi * p.current_loop_bandwidth * H), rel=1e-15)
    # The shipped preset's figures (README): ~6 kg of rotor on each leg, ~1080 N peak.
    assert 5.9 < p.reflected_inertia_kg < 6.0 and 1075 < p.max_force < 1085


def test_constant_current_accelerates_with_the_reflected_inertia_mass():
    # No friction; the current held from t = 0: the leg sees F = force_per_amp I alone.
    p = _params(coulomb_friction=0.0, viscous_friction=0.0)
    current, mass, duration = 2.0, 1.0, 0.3
    s, q, v, plant, plant_context = _slider(p, current * p.force_per_amp, mass=mass,
                                            initial_current=current, duration=duration)
    force = current * p.force_per_amp
    np.testing.assert_allclose(s["applied_leg_forces"][:, 0], force, rtol=1e-13)
    np.testing.assert_allclose(s["drive_currents"][:, 0], current, rtol=1e-13)
    assert plant.CalcMassMatrix(plant_context)[0, 0] == pytest.approx(
        mass + p.reflected_inertia_kg, rel=1e-13)
    # a = F / (m + J (2π/lead)² / η); the actuation is the force itself (Drake applies the
    # gear ratio to the inertia only). Discrete SAP step: v_N = a N h, q_N = a h² N(N+1)/2.
    a = force / (mass + p.reflected_inertia_kg)
    steps = round(duration / H)
    assert v == pytest.approx(a * duration, rel=1e-10)
    assert q == pytest.approx(a * H ** 2 * steps * (steps + 1) / 2, rel=1e-10)
    assert q == pytest.approx(0.5 * a * duration ** 2, rel=2 * H / duration)
    # Without the drive's inertia (the ideal leg) the same force gives m_total / m times more.
    assert a < force / mass / 5


def test_drive_numbers_as_the_plants_defaults_reach_every_new_context():
    p = _params(viscous_friction=40.0)
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlant(MultibodyPlantConfig(time_step=H), builder)
    body = plant.AddRigidBody("slider", SpatialInertia(1.0, np.zeros(3),
                                                        UnitInertia.SolidSphere(0.05)))
    joint = plant.AddJoint(PrismaticJoint("slide", plant.world_frame(), body.body_frame(),
                                          [1, 0, 0]))
    actuator = plant.AddJointActuator("slide_drive", joint)
    set_leg_drive_defaults(plant, [joint], p)
    plant.Finalize()
    context = plant.CreateDefaultContext()
    assert plant.CalcMassMatrix(context)[0, 0] == pytest.approx(1 + p.reflected_inertia_kg,
                                                               rel=1e-13)
    assert joint.GetDamping(context) == 40.0 and actuator.gear_ratio(context) == p.gear_ratio
    # After Finalize Drake would abort the process on a default damping: refused instead.
    with pytest.raises(ValueError, match="finalized"):
        set_leg_drive_defaults(plant, [joint], p)


def test_viscous_friction_is_the_joints_damping():
    p = _params(coulomb_friction=0.0, viscous_friction=40.0)
    current, mass, duration = 1.0, 1.0, 0.3
    _, _, v, _, _ = _slider(p, current * p.force_per_amp, mass=mass,
                            initial_current=current, duration=duration)
    force, m_total, c = current * p.force_per_amp, mass + p.reflected_inertia_kg, 40.0
    # SAP's implicit damping: v_(k+1) = (v_k + h F / M) / (1 + h c / M); to O(h) the
    # continuous F/c (1 - exp(-c t / M)).
    expected = 0.0
    for _ in range(round(duration / H)):
        expected = (expected + H * force / m_total) / (1 + H * c / m_total)
    assert v == pytest.approx(expected, rel=1e-10)
    assert v == pytest.approx(force / c * (1 - math.exp(-c * duration / m_total)), rel=5e-3)


def test_a_command_below_the_coulomb_level_does_not_move_the_leg():
    p = _params(viscous_friction=0.0)
    below = 0.8 * p.coulomb_friction
    s, q, v, _, _ = _slider(p, below, initial_current=below / p.force_per_amp, duration=1.0)
    # Stuck: the friction cancels the motor force exactly (tolerance 1e-9 m over 1 s).
    assert abs(q) < 1e-9 and abs(v) < 1e-9
    np.testing.assert_allclose(s["applied_leg_forces"][:, 0], 0.0, atol=1e-9)
    np.testing.assert_allclose(s["drive_currents"][:, 0], below / p.force_per_amp,
                               rtol=1e-12)


def test_a_load_below_the_coulomb_level_moves_the_leg_by_the_presliding_range_only():
    # A vertical leg with no command: gravity m g = 4.9 N < F_c = 10.7 N pulls it; it gives
    # way by m g / k (the presliding spring, k = 0.25 m / h²) and stays there.
    p = _params(viscous_friction=0.0)
    mass = 0.5
    s, q, v, _, _ = _slider(p, 0.0, mass=mass, vertical=True, duration=1.0)
    k = 0.25 * (p.reflected_inertia_kg + mass) / H ** 2
    assert mass * G < p.coulomb_friction
    assert q == pytest.approx(-mass * G / k, rel=1e-3)  # 7.7e-7 m
    assert abs(v) < 1e-9
    positions = s["plant_state"][:, 0]
    assert positions.min() > -1.01 * mass * G / k  # no overshoot past the spring's range
    # The same leg with no friction falls: g t² / 2 scaled by m / (m + reflected).
    free = _params(viscous_friction=0.0, coulomb_friction=0.0)
    _, q_free, _, _, _ = _slider(free, 0.0, mass=mass, vertical=True, duration=1.0)
    a = mass * G / (mass + p.reflected_inertia_kg)
    assert q_free == pytest.approx(-0.5 * a, rel=2e-3)


def test_a_command_above_the_coulomb_level_slides_against_it():
    p = _params(viscous_friction=0.0)
    above, mass, duration = 1.2 * p.coulomb_friction, 1.0, 1.0
    s, q, v, _, _ = _slider(p, above, mass=mass, initial_current=above / p.force_per_amp,
                            duration=duration)
    # Slides with the net force F - F_c from the first step on.
    a = (above - p.coulomb_friction) / (mass + p.reflected_inertia_kg)
    assert v == pytest.approx(a * duration, rel=1e-3)
    assert q == pytest.approx(0.5 * a * duration ** 2, rel=5e-3)
    np.testing.assert_allclose(s["applied_leg_forces"][1:, 0], above - p.coulomb_friction,
                               rtol=1e-9)


def test_the_current_limit_clamps_and_is_an_event():
    p = _params(coulomb_friction=0.0, viscous_friction=0.0)
    command = 2.0 * p.max_force
    s, _, _, _, _ = _slider(p, command, duration=0.2)
    limited, currents = s["current_limited"][:, 0], s["drive_currents"][:, 0]
    # From the first step the loop asks for more than the limit (the first step starts at
    # 0 A: the drive switches on at t = 0).
    assert limited[0] == 0.0 and np.all(limited[1:] == 1.0)
    np.testing.assert_allclose(currents[1:], p.current_limit, rtol=1e-14)
    np.testing.assert_allclose(s["applied_leg_forces"][1:, 0], p.max_force, rtol=1e-14)
    events = current_limit_events(s["time"], s["current_limited"],
                                  np.full((len(s["time"]), 1), command), p)
    assert len(events) == 1 and events[0]["leg"] == 1
    assert events[0]["first_time_s"] == pytest.approx(H)
    assert events[0]["total_time_s"] == pytest.approx(0.2, abs=1.5 * H)
    assert events[0]["worst_commanded_A"] == pytest.approx(2 * p.current_limit, rel=1e-12)
    # Below the limit: no clamp, no event.
    s, _, _, _, _ = _slider(p, 0.5 * p.max_force, duration=0.05)
    assert not s["current_limited"].any()
    assert current_limit_events(s["time"], s["current_limited"],
                                np.full((len(s["time"]), 1), 0.5 * p.max_force), p) == []


def test_the_current_loop_step_response_has_its_time_constant():
    # 20 Hz: tau = 7.96 ms, eight steps. A step of the command at t = 0 from 0 A.
    p = _params(coulomb_friction=0.0, viscous_friction=0.0, current_loop_bandwidth=20.0)
    target = 3.0
    s, _, _, _, _ = _slider(p, target * p.force_per_amp, duration=0.05)
    tau = 1 / (2 * math.pi * 20.0)
    t, current = s["time"], s["drive_currents"][:, 0]
    # The discrete pole exp(-h/tau) samples the first-order lag exactly: i(t_k) = I (1 -
    # exp(-t_k / tau)) is the current over step k.
    np.testing.assert_allclose(current, target * (1 - np.exp(-t / tau)), rtol=1e-12,
                               atol=1e-12)
    first = t[np.argmax(current >= (1 - math.exp(-1)) * target)]
    assert abs(first - tau) <= H
    # The applied force follows the current (no friction).
    np.testing.assert_allclose(s["applied_leg_forces"][:, 0], p.force_per_amp * current,
                               rtol=1e-12, atol=1e-12)


def _spring_run(params):
    """The slider under a state-feedback command f = -400 q - 5 v from q = 0.1 m: straight
    into the plant (``params`` None) or through drives. Returns the logged plant state."""
    builder = DiagramBuilder()
    plant, joint = _slider_plant(builder, 1.0)
    law = builder.AddSystem(MatrixGain(np.array([[-400.0, -5.0]])))
    builder.Connect(plant.get_state_output_port(), law.get_input_port())
    if params is None:
        builder.Connect(law.get_output_port(), plant.get_actuation_input_port())
    else:
        drives = add_leg_drives(builder, plant, [joint], params, time_step=H,
                                moving_masses=[1.0])
        builder.Connect(law.get_output_port(), drives.leg_force_command_input)
    logger = LogVectorOutput(plant.get_state_output_port(), builder, publish_period=H)
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    plant.SetPositions(plant_context, [0.1])
    if params is not None:
        apply_leg_drive_parameters(plant, [joint], plant_context, params)
        drives.set_initial_currents(context, [-40.0 / params.force_per_amp])
    Simulator(diagram, context).AdvanceTo(0.5)
    return logger.FindLog(context).data()


def test_a_fast_frictionless_drive_is_the_ideal_force_source():
    # The drive adds no delay of its own: with a current loop far above the step rate, no
    # friction and a negligible rotor (2e-9 kg reflected), a state-feedback law through the
    # drive moves the slider as the law straight into the plant does (to 6e-9 here: the
    # rotor; a one-step lag of the force changes the same run by 6e-2).
    drive = _params(current_loop_bandwidth=1e9, coulomb_friction=0.0, viscous_friction=0.0,
                    rotor_inertia=1e-15)
    np.testing.assert_allclose(_spring_run(drive), _spring_run(None), rtol=0, atol=1e-7)


def test_drives_refuse_a_plant_they_cannot_drive():
    builder = DiagramBuilder()
    plant, joint = _slider_plant(builder, 1.0)
    with pytest.raises(ValueError, match="time_step"):
        add_leg_drives(builder, plant, [joint], _params(), time_step=2 * H, moving_masses=[1])
    with pytest.raises(ValueError, match="moving_masses"):
        add_leg_drives(builder, plant, [joint], _params(), time_step=H, moving_masses=[-1])


def test_non_finite_forces_stop_the_run_by_name():
    with pytest.raises(DivergenceError, match="applied leg forces are not finite") as error:
        _slider(_params(), float("nan"), duration=0.01)
    assert error.value.signal == "applied_leg_forces" and error.value.time == 0.0


@pytest.mark.parametrize("changes, field, why", [
    ({"kind": "hydraulic"}, "drives.kind", "must be one of"),
    ({"kind": "electric", "preset": "no_such_cylinder"}, "drives.preset", "unknown preset"),
    ({"preset": DEFAULT_DRIVE_PRESET}, "drives.preset", "only kind 'electric'"),
    ({"screw_lead": 0.005}, "drives.screw_lead", "only kind 'electric'"),
    ({"kind": "electric", "screw_lead": 0.0}, "drives.screw_lead", "> 0"),
    ({"kind": "electric", "screw_lead": -0.005}, "drives.screw_lead", "> 0"),
    ({"kind": "electric", "rotor_inertia": 0.0}, "drives.rotor_inertia", "> 0"),
    ({"kind": "electric", "torque_constant": -1.0}, "drives.torque_constant", "> 0"),
    ({"kind": "electric", "current_limit": 0.0}, "drives.current_limit", "> 0"),
    ({"kind": "electric", "current_loop_bandwidth": 0.0}, "drives.current_loop_bandwidth",
     "> 0"),
    ({"kind": "electric", "efficiency": 0.0}, "drives.efficiency", "(0, 1]"),
    ({"kind": "electric", "efficiency": 1.2}, "drives.efficiency", "(0, 1]"),
    ({"kind": "electric", "viscous_friction": -0.1}, "drives.viscous_friction", ">= 0"),
    ({"kind": "electric", "coulomb_friction": -1.0}, "drives.coulomb_friction", ">= 0"),
    ({"kind": "electric", "coulomb_friction": float("nan")}, "drives.coulomb_friction",
     "finite number"),
    ({"kind": "electric", "screw_lead": True}, "drives.screw_lead", "finite number"),
    ({"kind": "electric", "current_limit": "5 A"}, "drives.current_limit", "finite number"),
])
def test_bad_drive_configs_are_refused_by_name(changes, field, why):
    config = DriveConfig(**changes)
    with pytest.raises(ValueError, match=field) as error:
        config.validate()
    assert why in str(error.value)
    with pytest.raises(ValueError, match=field):
        resolve_drives(config)


def test_each_kind_is_its_own_dataclass_and_numbers_override_the_preset():
    assert resolve_drives(DriveConfig()) == IdealDrive() == DriveConfig(kind="ideal").resolve()
    electric = resolve_drives(DriveConfig(kind="electric"))
    assert isinstance(electric, ElectricDrive)
    default = electric.params
    assert electric == resolve_drives(DriveConfig(kind="electric",
                                                  preset=DEFAULT_DRIVE_PRESET))
    changed = resolve_drives(DriveConfig(kind="electric", coulomb_friction=0.0,
                                         current_limit=2.0)).params
    assert changed.coulomb_friction == 0.0 and changed.current_limit == 2.0
    assert dataclasses.replace(changed, coulomb_friction=default.coulomb_friction,
                               current_limit=default.current_limit) == default
    with pytest.raises(ValueError, match="drives.efficiency"):
        DriveParameters(**{**dataclasses.asdict(default), "efficiency": 2.0})


def test_a_drives_mapping_reads_as_a_scenario_field_would():
    # What `drives:` of a scenario holds, through drake's typed loader.
    config = yaml_load_typed(schema=DriveConfig, data="kind: electric\ncoulomb_friction: 5\n")
    assert config == DriveConfig(kind="electric", coulomb_friction=5.0)
    assert resolve_drives(config).params.coulomb_friction == 5.0
    assert yaml_load_typed(schema=DriveConfig, data="{}") == DriveConfig()
    named = yaml_load_typed(schema=DriveConfig,
                            data=f"{{kind: electric, preset: {DEFAULT_DRIVE_PRESET}}}")
    assert resolve_drives(named) == resolve_drives(DriveConfig(kind="electric"))


def test_presets_are_read_and_every_number_is_cited():
    assert DEFAULT_DRIVE_PRESET in drive_preset_names()
    for name in drive_preset_names():
        data = load_drive_preset(name)
        sources = data["sources"]
        assert set(data["parameters"]) == set(DRIVE_NUMBERS)
        for field, entry in data["parameters"].items():
            source = sources[entry["source"]]
            assert source["url"].startswith("https://") and source["title"], field
            assert entry["unit"] and entry["note"], field
        p = resolve_drives(DriveConfig(kind="electric", preset=name)).params
        for field in DRIVE_NUMBERS:
            assert getattr(p, field) == float(data["parameters"][field]["value"])
        # The datasheet's peak load is what the numbers give (Kt I_max 2π η / lead).
        assert p.max_force == pytest.approx(data["checks"]["peak_force"]["value"], rel=0.01)
    shipped = load_drive_preset(DEFAULT_DRIVE_PRESET)["parameters"]
    # What the datasheet leaves out is marked as a typical value (and says so).
    typical = {f for f, e in shipped.items() if e.get("typical")}
    assert {"coulomb_friction", "viscous_friction", "rotor_inertia", "torque_constant",
            "current_loop_bandwidth"} <= typical
    assert {"screw_lead", "efficiency"}.isdisjoint(typical)


def _platform_run(mode, duration=0.2):
    """The platform holding its static-equilibrium forces from home for ``duration`` s:
    ``mode`` "today" (no drive code at all), "ideal" (``IdealDrive``'s add and apply),
    "restored" (an electric drive's plant part set in the Context, then the ideal drive's).
    Returns the plant state log."""
    builder = DiagramBuilder()
    gsp = add_gsp(builder)
    gsp.set_default_pose(gsp.geometry.home_position, gsp.geometry.home_quaternion)
    probe = gsp.plant.CreateDefaultContext()
    forces = gsp.static_equilibrium_forces(probe)
    source = builder.AddSystem(ConstantVectorSource(forces))
    command = gsp.plant.get_actuation_input_port()
    if mode != "today":
        legs = IdealDrive().add(builder, gsp, time_step=H)
        assert legs.applied_leg_forces_output is None  # the forces go in as they come
        command = legs.leg_force_command_input
    builder.Connect(source.get_output_port(), command)
    logger = LogVectorOutput(gsp.plant.get_state_output_port(), builder, publish_period=H)
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant_context = gsp.plant.GetMyMutableContextFromRoot(context)
    if mode == "restored":
        before = gsp.plant.CalcMassMatrix(plant_context)
        ElectricDrive(_params()).apply(gsp, plant_context)
        assert not np.array_equal(gsp.plant.CalcMassMatrix(plant_context), before)  # then:
    if mode != "today":
        IdealDrive().apply(gsp, plant_context)
    Simulator(diagram, context).AdvanceTo(duration)
    return logger.FindLog(context).data().copy()


def test_ideal_drives_give_todays_run_to_the_bit():
    today = _platform_run("today")
    np.testing.assert_array_equal(_platform_run("ideal"), today)
    np.testing.assert_array_equal(_platform_run("restored"), today)


def test_electric_drives_on_the_platform():
    builder = DiagramBuilder()
    gsp = add_gsp(builder)
    gsp.set_default_pose(gsp.geometry.home_position, gsp.geometry.home_quaternion)
    p = _params()
    forces = gsp.static_equilibrium_forces(gsp.plant.CreateDefaultContext())
    drives = ElectricDrive(p).add(builder, gsp, time_step=H)
    source = builder.AddSystem(ConstantVectorSource(forces))
    builder.Connect(source.get_output_port(), drives.leg_force_command_input)
    logger = LogVectorOutput(drives.applied_leg_forces_output, builder, publish_period=H)
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant_context = gsp.plant.GetMyMutableContextFromRoot(context)
    before = gsp.plant.CalcMassMatrix(plant_context)
    ElectricDrive(p).apply(gsp, plant_context)
    after = gsp.plant.CalcMassMatrix(plant_context)
    legs = gsp.prismatic_velocity_indices()
    # The reflected inertia sits on each prismatic coordinate's diagonal, nothing else moves.
    expected = before.copy()
    expected[legs, legs] += p.reflected_inertia_kg
    np.testing.assert_allclose(after, expected, rtol=1e-12, atol=1e-12)
    drives.set_initial_currents(context, forces / p.force_per_amp)
    Simulator(diagram, context).AdvanceTo(0.2)
    # The motor forces hold the platform's weight; the stick model cancels them at first (it
    # does not know the load), so each leg gives way by its load / k, the presliding spring
    # (2.8 µm here, within F_c / k = 7 µm), and from then on the friction holds nothing:
    # the applied forces are the static-equilibrium ones again (of the pose 3 µm lower).
    applied = logger.FindLog(context).data().T
    assert np.all(applied[0] == 0.0)
    np.testing.assert_allclose(applied[-20:], np.tile(forces, (20, 1)), rtol=1e-5)
    k = 0.25 * drives.drive.stick_mass / H ** 2
    q = gsp.plant.GetPositions(plant_context)[gsp.prismatic_position_indices()]
    np.testing.assert_allclose(q, -forces / k, rtol=1e-3)
    assert np.all(np.abs(q) < drives.drive.presliding)
    np.testing.assert_allclose(drives.drive.anchors(context), 0.0, atol=1e-15)


def test_each_kind_gives_the_hold_its_inertia_and_the_run_its_events():
    inertia = np.diag(np.arange(1.0, 7.0))
    assert IdealDrive().hold_inertia(inertia) is inertia
    electric = ElectricDrive(_params())
    np.testing.assert_array_equal(electric.hold_inertia(inertia), inertia + np.diag(
        np.full(6, electric.params.reflected_inertia_kg)))
    time = np.arange(4) * H
    status = np.zeros((4, 12))
    status[2:, 6 + 3] = 1.0  # leg 4's current clipped from step 2 on
    forces = np.full((4, 6), 2.0 * electric.params.max_force)
    signals = {"time": time, "status": status, "leg_forces": forces}
    assert IdealDrive().events(signals) == {}
    (event,) = electric.events(signals)["current_limited"]
    assert event["leg"] == 4 and event["first_time_s"] == pytest.approx(2 * H)
    assert event["worst_commanded_A"] == pytest.approx(2 * electric.params.current_limit)
    assert IdealDrive.logged_ports == () and "drive_currents" in ElectricDrive.logged_ports


@dataclasses.dataclass(frozen=True)
class _HalfDrive:
    """A toy kind of drive, added as a new kind would be (one class, one DRIVE_KINDS entry):
    legs that deliver half the commanded force, with its own hold inertia and events."""

    kind = "half"
    config_fields = ("coulomb_friction",)  # reuses a field: DriveConfig is not changed here
    logged_ports = ("drive_currents",)

    @classmethod
    def check_config(cls, config):
        if config.coulomb_friction is not None and config.coulomb_friction < 0:
            raise ValueError("drives.coulomb_friction: must be >= 0")

    @classmethod
    def from_config(cls, config):
        return cls()

    def add(self, builder, gsp, *, time_step):
        from pydrake.systems.primitives import Gain

        from gsp_drake.station.drives.ideal import ForceSources

        half = builder.AddNamedSystem("half_drive", Gain(0.5, 6))
        builder.Connect(half.get_output_port(), gsp.plant.get_actuation_input_port())
        zeros = builder.AddNamedSystem("half_currents", ConstantVectorSource(np.full(6, 7.0)))
        return ForceSources(leg_force_command_input=half.get_input_port(),
                            drive_currents_output=zeros.get_output_port(),
                            current_limited_output=zeros.get_output_port(),
                            applied_leg_forces_output=half.get_output_port())

    def apply(self, gsp, plant_context):
        for joint in gsp.prismatic:
            joint.SetDamping(plant_context, 3.0)

    def hold_inertia(self, inertia):
        return inertia + np.eye(6)

    def events(self, signals):
        return {"half": [{"steps": len(signals["time"])}]}


def test_a_new_kind_of_drive_needs_its_class_and_its_entry_only(monkeypatch):
    # Nothing in the station, its Context, its loggers, the hold or the metrics names a kind:
    # a kind they do not know is built, applied, logged, held and reported through its own
    # methods.
    from gsp_drake.hardware.station_program import hold_inertia
    from gsp_drake.metrics import run_metrics
    from gsp_drake.simulation import build_closed_loop, load_scenario, simulate
    from gsp_drake.station.drives import config as drive_config

    monkeypatch.setitem(drive_config.DRIVE_KINDS, "half", _HalfDrive)
    with pytest.raises(ValueError, match="drives.preset = x: only kind 'electric' takes a "
                                         r"preset \(kind is 'half'\)"):
        DriveConfig(kind="half", preset="x").validate()
    scenario = load_scenario("vertical_lift", overlay="{duration: 0.05, drives: {kind: half}}")
    loop = build_closed_loop(scenario, "pd")
    assert loop.station.drive == _HalfDrive() and not loop.station.commanded_is_applied
    context = loop.default_context()
    plant_context = loop.gsp.plant.GetMyContextFromRoot(context)
    assert all(joint.GetDamping(plant_context) == 3.0 for joint in loop.gsp.prismatic)
    metrics, signals = run_metrics(simulate(loop, context))
    assert metrics["status"] == "ok" and metrics["events"]["half"] == [{"steps": 51}]
    np.testing.assert_array_equal(signals["applied_leg_forces"], 0.5 * signals["leg_forces"])
    np.testing.assert_array_equal(signals["drive_currents"], 7.0)
    geometry = loop.station.geometry
    np.testing.assert_allclose(hold_inertia(geometry, _HalfDrive()),
                               hold_inertia(geometry, IdealDrive()) + np.eye(6), atol=1e-12)
