"""Motion cueing on known answers: the classical washout filter (a Drake Diagram run by Drake's
Simulator), the vestibular model, the motion CSVs and the shipped manoeuvres against the
platform's stroke."""

import math

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput

from gsp_drake.cueing.motion_csv import (
    MANOEUVRES,
    VehicleMotion,
    load_manoeuvre,
    manoeuvre_path,
    parse_motion_csv,
    read_motion_csv,
    resample,
    write_motion_csv,
)
from gsp_drake.cueing.vestibular import (
    CANALS,
    OTOLITHS,
    perceived,
    perception_errors,
    platform_motion,
)
from gsp_drake.cueing.washout import (
    CueingParameters,
    make_cueing_filter,
    simulate_cueing,
)
from gsp_drake.cueing.workspace import (
    DEFAULT_MARGIN,
    evaluate_cueing,
    run_margins,
    workspace_scale,
)
from gsp_drake.kinematics.poses import rpy_quaternion
from tests.conftest import load_script

G = 9.81
H = 0.001  # the loop's period
HOME = np.array([0.0, 0.0, 1.0])


def _grid(duration, step=H):
    return np.arange(int(round(duration / step)) + 1) * step


def _at_rest(time):
    motion = np.zeros((len(time), 6))
    motion[:, 2] = G
    return motion


def _run(time, motion, parameters=None, step=H):
    return simulate_cueing(time, motion, parameters, time_step=step, home_position=HOME)


# --- the filter ---------------------------------------------------------------------------

@pytest.fixture(scope="module")
def surge_step():
    """A 1 m/s² surge step at t = 1 s, held for 44 s (the washout's time constant is 8 s)."""
    time = _grid(45.0)
    motion = _at_rest(time)
    motion[time >= 1.0, 0] = 1.0
    return time, motion, _run(time, motion)


def test_surge_step_tilts_to_asin_f_over_g_and_returns_home(surge_step):
    time, _, run = surge_step
    pitch = run.pose_rpy[:, 4]
    expected = math.asin(1.0 / G)  # 5.85°
    assert math.degrees(expected) == pytest.approx(5.85, abs=0.005)
    # Nose-up (negative pitch about y-left), settled within 1 % (in fact exactly).
    assert -pitch[-1] == pytest.approx(expected, rel=0.01)
    assert -pitch[-1] == pytest.approx(expected, rel=1e-9)
    limit = math.radians(CueingParameters().tilt_rate_limit_deg_s)
    assert np.max(np.abs(np.diff(pitch))) / H <= limit * (1 + 1e-9)
    reached = time[np.argmax(-pitch >= 0.99 * expected)]
    assert reached - 1.0 >= 0.99 * expected / limit
    # The translational cue is washed out: home within 1 mm once the filter has settled.
    offset = run.position - HOME
    assert np.max(np.abs(offset)) > 0.02  # it did move (an onset cue)
    assert np.max(np.abs(offset[time >= 40.0])) < 1e-3
    assert np.all(np.abs(run.pose_rpy[:, [3, 5]]) == 0.0)  # no roll, no yaw


def test_surge_step_is_felt_forward_on_the_platform(surge_step):
    """The platform's own specific force (finite differences of its poses, gravity through its
    attitude) has the vehicle's sign from the onset on, and settles at the vehicle's 1 m/s²
    through the tilt alone."""
    time, _, run = surge_step
    felt = platform_motion(time, run.position, run.quaternion).specific_force
    after = time > 1.0 + 1.5 * H
    assert np.all(felt[after, 0] > 0.0)
    assert felt[-1, 0] == pytest.approx(1.0, abs=1e-4)
    assert felt[-1, 2] == pytest.approx(G * math.cos(math.asin(1.0 / G)), abs=1e-4)


def test_large_step_tilts_at_the_rate_limit():
    """3 m/s²: the low-passed target outruns 3 °/s, so the tilt ramps at exactly the limit."""
    time = _grid(20.0, 0.01)
    motion = _at_rest(time)
    motion[time >= 1.0, 0] = -3.0  # braking: nose down (positive pitch)
    run = _run(time, motion, step=0.01)
    rate = np.diff(run.pose_rpy[:, 4]) / 0.01
    limit = math.radians(3.0)
    assert np.max(np.abs(rate)) == pytest.approx(limit, rel=1e-9)
    assert np.sum(np.isclose(rate, limit, rtol=1e-9)) * 0.01 > 4.0  # seconds at the limit
    assert run.pose_rpy[-1, 4] == pytest.approx(math.asin(3.0 / G), rel=1e-6)


def test_steady_coordinated_turn_gives_no_sway_and_no_roll():
    """A banked turn (bank 25° at 60 m/s): the specific force stays on the head's z axis,
    (0, 0, g / cos φ), the body rates are (0, Ω sin φ, Ω cos φ). No roll at all; the sway
    (a second-order coupling of the transient pitch and yaw cues) stays below 1 mm and the
    lateral force the platform gives below 0.005 m/s² (a tenth of the otoliths' threshold).
    A car's flat turn of the same lateral acceleration does roll and sway the platform."""
    time = _grid(12.0)
    bank, speed = math.radians(-25.0), 60.0
    rate = G * math.tan(-bank) / speed
    coordinated = _at_rest(time)
    turning = time >= 0.5
    coordinated[turning, 2] = G / math.cos(bank)
    coordinated[turning, 4] = rate * math.sin(bank)
    coordinated[turning, 5] = rate * math.cos(bank)
    flat = _at_rest(time)
    flat[turning, 1] = speed * rate
    flat[turning, 5] = rate
    for motion, banked in ((coordinated, True), (flat, False)):
        run = _run(time, motion)
        felt = platform_motion(time, run.position, run.quaternion).specific_force
        sway = np.max(np.abs(run.position[:, 1]))
        roll = np.max(np.abs(run.pose_rpy[:, 3]))
        if banked:
            assert roll == 0.0
            assert sway < 1e-3
            assert np.max(np.abs(felt[:, 1])) < 5e-3
            assert np.max(np.abs(run.position[:, 2] - HOME[2])) > 0.01  # it heaves
        else:
            assert roll == pytest.approx(math.radians(20.0))  # the tilt limit
            assert run.pose_rpy[-1, 3] > 0  # right side down: felt to the left
            assert sway > 0.05
            assert felt[-1, 1] == pytest.approx(G * math.sin(math.radians(20.0)), rel=1e-3)


def test_causality():
    """Two inputs equal up to t = 0.6 s and different after: the outputs are equal, to the
    bit, at every step up to 0.6 s (and differ after)."""
    rng = np.random.default_rng(7)
    time = _grid(1.2)
    first = _at_rest(time) + rng.normal(0.0, [1.0, 1.0, 1.0, 0.1, 0.1, 0.1],
                                        (len(time), 6))
    second = first.copy()
    cut = time > 0.6
    second[cut] += rng.normal(0.0, 1.0, (cut.sum(), 6))
    a, b = _run(time, first), _run(time, second)
    assert np.array_equal(a.pose[~cut], b.pose[~cut])
    assert np.array_equal(a.pose_rpy[~cut], b.pose_rpy[~cut])
    assert not np.allclose(a.pose[cut], b.pose[cut])


def test_commanded_leg_trajectory_is_causal():
    """What the loop is given (``DesiredSamples.from_poses`` of the filter's poses: leg
    lengths, and their velocities and accelerations by central differences) at step k uses
    the vehicle's motion up to t_k only: the filter's pose at k + 1 is a function of its
    state and input at k (D = 0). Two motions equal up to the sample at 0.6 s give the same
    samples, to the bit, up to that step."""
    from gsp_drake.geometry import GspGeometry
    from gsp_drake.stack.desired_trajectory import DesiredSamples

    geometry = GspGeometry.default()
    rng = np.random.default_rng(11)
    time = _grid(1.2)
    first = _at_rest(time) + rng.normal(0.0, [1.0, 1.0, 1.0, 0.1, 0.1, 0.1], (len(time), 6))
    second = first.copy()
    last = int(round(0.6 / H))
    second[last + 1:] += rng.normal(0.0, 1.0, (len(time) - last - 1, 6))
    a, b = (DesiredSamples.from_poses(geometry, simulate_cueing(
        time, motion, time_step=H, home_position=geometry.home_position).pose, H)
        for motion in (first, second))
    for name in ("desired_leg_lengths", "desired_leg_velocities", "desired_leg_accelerations",
                 "desired_pose"):
        x, y = getattr(a, name), getattr(b, name)
        assert np.array_equal(x[:last + 1], y[:last + 1]), name
        assert not np.array_equal(x[last + 1:], y[last + 1:]), name


def test_pose_is_absolute_and_its_quaternion_is_its_rpy():
    time = _grid(3.0, 0.01)
    motion = _at_rest(time)
    motion[:, 0] = np.sin(2 * time)
    motion[:, 1] = 0.5 * np.cos(3 * time)
    motion[:, 3:] = 0.2 * np.sin(np.outer(time, [1.0, 1.5, 2.0]))
    home = np.array([0.1, -0.2, 0.9])
    run = simulate_cueing(time, motion, time_step=0.01, home_position=home)
    assert np.array_equal(run.pose[0], np.r_[home, 1.0, 0.0, 0.0, 0.0])
    np.testing.assert_allclose(run.pose[:, :3], run.pose_rpy[:, :3], atol=0, rtol=0)
    np.testing.assert_allclose(run.quaternion, rpy_quaternion(*run.pose_rpy[:, 3:].T),
                               atol=1e-14)
    assert np.max(np.abs(run.pose_rpy[:, 3:])) > 0.01


def test_filter_diagram_ports_and_refusals():
    diagram = make_cueing_filter(time_step=H, home_position=HOME)
    assert diagram.GetInputPort("vehicle_motion").size() == 6
    assert diagram.GetOutputPort("platform_pose").size() == 7
    assert diagram.GetOutputPort("platform_pose_rpy").size() == 6
    with pytest.raises(ValueError, match="time_step"):
        make_cueing_filter(time_step=0.0, home_position=HOME)
    with pytest.raises(ValueError, match="home_position"):
        make_cueing_filter(time_step=H, home_position=[0.0, np.nan, 1.0])
    with pytest.raises(ValueError, match="translational_frequency"):
        CueingParameters(translational_frequency=-1.0)
    with pytest.raises(ValueError, match="tilt_limit_deg"):
        CueingParameters(tilt_limit_deg=90.0)
    with pytest.raises(ValueError, match="rotational_scale"):
        CueingParameters(rotational_scale=[1.0, 2.0])


def test_filter_in_a_diagram_at_rest_stays_home():
    """The Diagram in a user's builder (Drake's Simulator, a constant source): a vehicle at
    rest leaves the platform at home, level, to the bit."""
    builder = DiagramBuilder()
    cueing = builder.AddSystem(make_cueing_filter(time_step=H, home_position=HOME))
    source = builder.AddSystem(ConstantVectorSource([0.0, 0.0, G, 0.0, 0.0, 0.0]))
    builder.Connect(source.get_output_port(), cueing.GetInputPort("vehicle_motion"))
    log = LogVectorOutput(cueing.GetOutputPort("platform_pose"), builder, H)
    simulator = Simulator(builder.Build())
    simulator.AdvanceTo(0.2)
    data = log.FindLog(simulator.get_context()).data().T
    assert data.shape == (201, 7)
    assert np.all(data == np.r_[HOME, 1.0, 0.0, 0.0, 0.0])


# --- the vestibular model -----------------------------------------------------------------

def _held_step_response(step_integral, time, start, step):
    """The exact response to what lsim feeds between samples (linear interpolation): an
    input rising linearly from 0 at ``start`` - ``step`` to 1 at ``start``, then held. It is
    the difference of two ramp responses (``step_integral``: the integral of the step
    response, zero before 0), divided by the ramp's duration."""
    before = np.maximum(time - (start - step), 0.0)
    after = np.maximum(time - start, 0.0)
    return (step_integral(before) - step_integral(after)) / step


def test_otolith_step_response_and_steady_gain():
    """A 1 m/s² step of surge: the closed-form response of K(τa s + 1)/((τL s + 1)(τS s + 1)),
    whose step response K [1 - (τL - τa)/(τL - τS) e^(-t/τL) - (τa - τS)/(τL - τS) e^(-t/τS)]
    settles at its DC gain K = 0.4."""
    step = 0.01
    time = _grid(120.0, step)
    force = np.tile([0.0, 0.0, G], (len(time), 1))
    force[time >= 1.0 - 1e-9, 0] = 1.0
    felt, _ = perceived(time, force, np.zeros_like(force))
    m = OTOLITHS
    a, b = (m.long - m.lead) / (m.long - m.short), (m.lead - m.short) / (m.long - m.short)

    def step_integral(s):
        return m.gain * (s - a * m.long * (1 - np.exp(-s / m.long))
                         - b * m.short * (1 - np.exp(-s / m.short)))

    closed = _held_step_response(step_integral, time, 1.0, step)
    np.testing.assert_allclose(felt[:, 0], closed, rtol=0, atol=1e-9)
    numerator, denominator = m.transfer_function()
    assert numerator[-1] / denominator[-1] == pytest.approx(0.4)
    assert m.steady_gain == 0.4
    assert felt[-1, 0] == pytest.approx(0.4, abs=1e-3)
    assert felt[-1, 2] == pytest.approx(0.4 * G, abs=1e-9)  # gravity: steady from the start
    assert abs(felt[-1, 1]) < 1e-12


def test_canals_feel_a_constant_rotation_fade_away():
    """A constant 0.2 rad/s yaw from t = 1 s: the canals' response (closed form by residues of
    τa τL s / ((τa s + 1)(τL s + 1)(τS s + 1))) rises to about the rate and decays to zero
    (zero DC gain: a high-pass)."""
    step = 0.02
    time = _grid(600.0, step)
    rate = np.zeros((len(time), 3))
    rate[time >= 1.0 - 1e-9, 2] = 0.2
    _, felt = perceived(time, np.tile([0.0, 0.0, G], (len(time), 1)), rate)
    c = CANALS
    poles = -1.0 / np.array([c.adaptation, c.long, c.short])
    residues = [p / (c.short * np.prod([p - q for q in poles if q != p])) for p in poles]

    def step_integral(s):
        return sum(r / p * (np.exp(p * s) - 1.0) for r, p in zip(residues, poles))

    closed = 0.2 * _held_step_response(step_integral, time, 1.0, step)
    np.testing.assert_allclose(felt[:, 2], closed, rtol=0, atol=1e-9)
    assert np.max(felt[:, 2]) == pytest.approx(0.2, rel=0.01)
    assert abs(felt[-1, 2]) < 1e-3 * 0.2
    assert np.polyval(c.transfer_function()[0], 0.0) == 0.0 and c.steady_gain == 0.0


def test_perception_errors_of_a_copy_and_a_delayed_copy():
    step = 0.01
    time = _grid(40.0, step)
    burst = np.where((time > 2) & (time < 30), np.sin(np.pi * (time - 2) / 28) ** 2, 0.0)
    force = np.tile([0.0, 0.0, G], (len(time), 1))
    force[:, 0] = burst * (np.sin(1.3 * time) + 0.5 * np.sin(3.7 * time + 1.0))
    rate = np.zeros((len(time), 3))
    rate[:, 2] = burst * (0.1 * np.sin(0.9 * time) + 0.05 * np.sin(2.9 * time))
    vehicle = VehicleMotion(time, force, rate)
    same = perception_errors(vehicle, vehicle)
    assert same["perceived_specific_force"]["x"]["rms_error_m_s2"] == 0.0
    assert same["perceived_specific_force"]["x"]["lag_s"] == 0.0
    assert same["perceived_specific_force"]["y"]["lag_s"] is None  # no motion on y
    delay = 30  # samples: 0.3 s; the burst starts and ends at rest, so this is its exact copy
    late = VehicleMotion(time, np.vstack([np.repeat(force[:1], delay, 0), force[:-delay]]),
                         np.vstack([np.repeat(rate[:1], delay, 0), rate[:-delay]]))
    errors = perception_errors(vehicle, late)
    assert errors["perceived_specific_force"]["x"]["lag_s"] == pytest.approx(0.3)
    assert errors["perceived_angular_velocity"]["z"]["lag_s"] == pytest.approx(0.3)
    assert errors["perceived_specific_force"]["x"]["peak_error_m_s2"] > 0.1


def test_platform_motion_of_a_tilted_and_a_turning_platform():
    time = _grid(2.0, 0.01)
    tilt = math.radians(10.0)
    position = np.tile(HOME, (len(time), 1))
    quaternion = rpy_quaternion(np.zeros_like(time), np.full_like(time, -tilt),
                                0.3 * time)  # nose up 10°, yawing at 0.3 rad/s
    felt = platform_motion(time, position, quaternion)
    np.testing.assert_allclose(felt.specific_force,
                               np.tile([G * math.sin(tilt), 0.0, G * math.cos(tilt)],
                                       (len(time), 1)), atol=1e-9)
    # body rates of a yaw about the base's vertical, seen in the pitched platform frame
    np.testing.assert_allclose(felt.angular_velocity,
                               np.tile([0.3 * math.sin(tilt), 0.0, 0.3 * math.cos(tilt)],
                                       (len(time), 1)), atol=1e-4)


# --- motion CSV ---------------------------------------------------------------------------

GOOD = "t,fx,fy,fz,wx,wy,wz\n0,0,0,9.81,0,0,0\n0.05,0.1,0,9.81,0,0,0.01\n0.1,0.2,0,9.81,0,0,0\n"


@pytest.mark.parametrize("text, message", [
    (GOOD.replace("wy,", ""), "missing column wy"),
    (GOOD.replace("0.1,0.2", "0.1,nan"), "column fx at line 4 is 'nan': not finite"),
    (GOOD.replace("0.05,0.1", "0.05,fast"), "column fx at line 3 is 'fast': not a number"),
    (GOOD.replace("0.1,0.2", "0.05,0.2"), "column t does not increase at line 4"),
    (GOOD.replace("0.1,0.2", "0.5,0.2"), "sample rate is below 10 Hz"),
    (GOOD.replace("9.81", "0.0"), "column fz averages 0 m/s²: the specific force must "
                                  "include gravity"),
    ("", "empty"),
    (GOOD.splitlines()[0] + "\n0,0,0,9.81,0,0,0\n", "1 sample"),
])
def test_bad_motion_csv_is_refused_by_name(text, message):
    with pytest.raises(ValueError, match=message.replace("(", r"\(")):
        parse_motion_csv(text)


def test_motion_csv_round_trip_resampling_and_long_values(tmp_path):
    motion = parse_motion_csv(GOOD.replace("t,fx", "fx_extra,t,fx").replace("\n0", "\n7,0"))
    path = write_motion_csv(tmp_path / "m.csv", motion)
    again = read_motion_csv(path)
    np.testing.assert_array_equal(again.samples, motion.samples)
    grid = resample(again, 0.01)
    assert len(grid.time) == 11 and grid.time[-1] == pytest.approx(0.1)
    assert grid.specific_force[5, 0] == pytest.approx(0.1)
    with pytest.raises(ValueError, match="more than once"):
        parse_motion_csv(GOOD.replace("wz", "wy"))
    huge = GOOD.replace("0.05,0.1", "0.05," + "x" * 10_000)
    with pytest.raises(ValueError, match=r"\(10002 characters\)"):
        parse_motion_csv(huge)
    with pytest.raises(ValueError, match="cannot read"):
        read_motion_csv(tmp_path / "absent.csv")


# --- shipped manoeuvres -------------------------------------------------------------------

def test_shipped_manoeuvres_are_not_stale_and_are_physical():
    texts = load_script("make_manoeuvres").manoeuvre_texts()
    for name in MANOEUVRES:
        assert manoeuvre_path(name).read_text() == texts[name], f"{name}: rerun the script"
    braking = load_manoeuvre("braking_stop")
    assert np.array_equal(braking.specific_force[0], [0.0, 0.0, G])  # at rest: +g
    assert braking.specific_force[:, 0].min() == pytest.approx(-6.0)
    speed_lost = -np.trapezoid(braking.specific_force[:, 0], braking.time)
    assert speed_lost == pytest.approx(50 / 3.6, rel=1e-3)
    turn = load_manoeuvre("sustained_turn")
    assert np.max(np.abs(turn.specific_force[:, :2])) < 1e-5  # coordinated: no side force
    bank = math.atan(120 * 0.514444 * math.radians(3.0) / G)
    holding = (turn.time > 5.0) & (turn.time < 23.0)
    np.testing.assert_allclose(turn.specific_force[holding, 2], G / math.cos(bank), atol=1e-5)
    np.testing.assert_allclose(turn.angular_velocity[holding, 1:],
                               np.tile([-math.radians(3) * math.sin(bank),
                                        math.radians(3) * math.cos(bank)],
                                       (holding.sum(), 1)), atol=1e-5)
    lane = load_manoeuvre("double_lane_change")
    assert np.max(np.abs(lane.specific_force[:, 1])) == pytest.approx(4.9, abs=0.05)
    takeoff = load_manoeuvre("takeoff_roll")
    assert takeoff.specific_force[-1, 0] == pytest.approx(2.5)


@pytest.fixture(scope="module")
def manoeuvre_runs():
    runs = {}
    for name in MANOEUVRES:
        grid = resample(load_manoeuvre(name), H)
        runs[name] = _run(grid.time, grid.samples)
    return runs


@pytest.mark.parametrize("name", MANOEUVRES)
def test_shipped_manoeuvre_stays_inside_the_stroke(manoeuvre_runs, name):
    """At the default scale, at the loop's 1 kHz, every leg stays at least 1 cm from its
    stroke limits (inverse kinematics of Table 1): no stroke event."""
    margins = run_margins(manoeuvre_runs[name])
    assert margins.min_margin_m >= DEFAULT_MARGIN
    assert margins.stroke_events == []


def test_workspace_scale_is_the_margin_limit():
    """The factor found keeps the 1 cm margin; a factor two tolerances larger does not."""
    motion = load_manoeuvre("braking_stop")
    found = workspace_scale(motion, time_step=0.01, tolerance=0.02)
    assert found.feasible and not found.at_max_factor
    assert found.min_margin_m >= DEFAULT_MARGIN
    grid = resample(motion, 0.01)
    beyond = _run(grid.time, grid.samples,
                  CueingParameters().with_translational_factor(found.factor + 0.04), 0.01)
    assert run_margins(beyond).min_margin_m < DEFAULT_MARGIN
    assert found.factor > 1.0  # the default keeps room to spare
    easy = workspace_scale(load_manoeuvre("bumpy_road"), time_step=0.01, max_factor=2.0)
    assert easy.at_max_factor and easy.factor == 2.0 and easy.runs == 1


def test_evaluate_cueing_report():
    report = evaluate_cueing(load_manoeuvre("takeoff_roll"), time_step=0.01)
    assert report["peak_attitude_deg"][1] == pytest.approx(math.degrees(math.asin(2.5 / G)),
                                                          rel=1e-3)
    assert report["stroke"]["min_margin_m"] > DEFAULT_MARGIN
    x = report["perceived_specific_force"]["x"]
    assert 0 < x["rms_error_m_s2"] < x["peak_error_m_s2"] < 2.5
    assert report["perceived_angular_velocity"]["x"]["lag_s"] is None
