"""``gsp-drake cue`` end to end: a vehicle's motion through the cueing filter and the real
closed loop (Drake's Simulator, the station's plant), its files, and its refusals."""

import json
import math

import numpy as np
import pytest

from gsp_drake import ForwardKinematics
from gsp_drake.cli import main
from gsp_drake.cueing.figures import CUE_AXES
from gsp_drake.cueing.motion_csv import COLUMNS, VehicleMotion, load_manoeuvre, write_motion_csv
from gsp_drake.cueing.report import quaternion_rpy, resolve_motion
from gsp_drake.geometry import GspGeometry
from gsp_drake.kinematics.poses import inverse_kinematics
from gsp_drake.kinematics.trajectories import PoseTrajectory, Term, TrajectoryConfig
from gsp_drake.simulation.closed_loop import build_closed_loop
from gsp_drake.simulation.scenarios import ScenarioConfig
from gsp_drake.stack.desired_trajectory import DesiredSamples

G = 9.81
AXES = ("x", "y", "z")


def _motion(duration=1.0, rate=100.0):
    """A short drive at ``rate``: a surge onset from 0.2 s, a lateral swerve and a yaw."""
    t = np.arange(int(round(duration * rate)) + 1) / rate
    onset = np.clip((t - 0.2) / 0.3, 0.0, 1.0)
    samples = np.zeros((len(t), 6))
    samples[:, 0] = 2.0 * onset ** 2 * (3 - 2 * onset)
    samples[:, 1] = 1.5 * np.sin(2 * np.pi * 1.0 * t) * onset
    samples[:, 2] = G
    samples[:, 3] = 0.1 * np.sin(2 * np.pi * 0.8 * t)
    samples[:, 5] = 0.2 * np.sin(2 * np.pi * 0.7 * t) * onset
    return VehicleMotion.from_samples(t, samples)


@pytest.fixture(scope="module")
def cue_run(tmp_path_factory):
    """One 1 s cue run through the CLI, with the replay."""
    folder = tmp_path_factory.mktemp("cue")
    csv = write_motion_csv(folder / "drive.csv", _motion())
    out = folder / "out"
    assert main(["cue", str(csv), "--out", str(out), "--html"]) == 0
    return out


def test_cue_writes_its_files_and_keys(cue_run):
    names = {"cue.json", "cue.npz", "replay.html", *(f"cue_{a}.png" for a, _, _ in CUE_AXES)}
    assert names <= {p.name for p in cue_run.iterdir()}
    for name, _, _ in CUE_AXES:
        assert (cue_run / f"cue_{name}.png").stat().st_size > 20_000
    assert (cue_run / "replay.html").stat().st_size > 1_000_000
    metrics = json.loads((cue_run / "cue.json").read_text())
    assert metrics["status"] == "ok"
    assert metrics["controller"] == "finite_time_smc" and metrics["mass_scale"] == 1.2
    assert metrics["duration_s"] == pytest.approx(1.0) and metrics["time_step_s"] == 0.001
    for block in ("perceived", "perceived_commanded"):
        for key, unit in (("perceived_specific_force", "m_s2"),
                          ("perceived_angular_velocity", "rad_s")):
            for axis in AXES:
                row = metrics[block][key][axis]
                assert set(row) == {f"rms_error_{unit}", f"peak_error_{unit}", "lag_s"}
                assert 0.0 <= row[f"rms_error_{unit}"] <= row[f"peak_error_{unit}"]
    # The vehicle's surge and sway are perceived; a 1 s cue gives them only in part.
    felt = metrics["perceived_vehicle_rms"]["specific_force_m_s2"]
    assert felt["x"] > 0.1 and felt["y"] > 0.1
    assert metrics["events"] == {"stroke_limit": [], "force_clamped": []}
    assert min(metrics["margins"]["min_stroke_margin_m"]) > 0.05
    assert len(metrics["average_tracking_error_m"]) == 6
    assert metrics["max_loop_closure_violation_m"] < 1e-5
    assert metrics["cueing_parameters"]["tilt_gain"] == 1.0


def test_platform_pose_is_the_true_pose_and_follows_the_commanded_one(cue_run):
    data = np.load(cue_run / "cue.npz")
    time, commanded, actual = data["time"], data["commanded_pose"], data["platform_pose"]
    assert time.shape == (1001,) and commanded.shape == actual.shape == (1001, 7)
    assert time[-1] == pytest.approx(1.0)
    geometry = GspGeometry.default()
    # It moved: the surge onset and the sway, the rotational cues.
    offset = commanded[:, :3] - geometry.home_position
    assert np.max(np.abs(offset[:, 0])) > 2e-3 and np.max(np.abs(offset[:, 1])) > 2e-3
    assert np.max(np.abs(data["commanded_pose_rpy"][:, 3:]), axis=0).min() > 1e-3
    # The ghost of the replay (the run's desired pose) is the commanded pose, and the loop's
    # desired leg lengths are its inverse kinematics.
    np.testing.assert_array_equal(data["desired_pose"], commanded)
    np.testing.assert_allclose(data["desired_leg_lengths"],
                               inverse_kinematics(geometry, commanded[:, :3], commanded[:, 3:]),
                               rtol=0, atol=1e-15)
    # platform_pose is the platform's actual pose: forward kinematics of the plant's own leg
    # lengths gives it (to the compliant joints' gap), not the commanded one.
    fk = ForwardKinematics(geometry)
    steps = np.arange(0, 1001, 50)
    solved = fk.solve(data["leg_lengths"][steps])
    np.testing.assert_allclose(solved.position, actual[steps, :3], atol=2e-6)
    np.testing.assert_allclose(np.abs(np.einsum("ij,ij->i", solved.quaternion,
                                                 actual[steps, 3:])), 1.0, atol=1e-9)
    # ... and it follows the commanded pose to a fraction of a millimetre and of a degree.
    error = np.linalg.norm(actual[:, :3] - commanded[:, :3], axis=1)
    assert 1e-6 < error.max() < 1e-3
    attitude = np.abs(quaternion_rpy(actual[:, 3:]) - quaternion_rpy(commanded[:, 3:]))
    assert attitude.max() < math.radians(0.1)
    np.testing.assert_allclose(quaternion_rpy(commanded[:, 3:]), data["commanded_pose_rpy"][:, 3:],
                               atol=1e-12)
    metrics = json.loads((cue_run / "cue.json").read_text())
    assert metrics["pose_tracking"]["max_position_error_m"] == pytest.approx(error.max())
    # Perception: the platform's actual motion is felt as the commanded one, give or take
    # the loop's chattering (what the two perceived errors differ by).
    for axis in AXES:
        felt = data["perceived_platform_specific_force"][:, AXES.index(axis)]
        meant = data["perceived_commanded_specific_force"][:, AXES.index(axis)]
        assert np.sqrt(np.mean((felt - meant) ** 2)) < 0.05
    # At rest at t = 0: the vestibular model starts from the rest state on every motion.
    for key in ("vehicle", "commanded", "platform"):
        np.testing.assert_allclose(data[f"perceived_{key}_specific_force"][0],
                                   [0.0, 0.0, 0.4 * G], atol=1e-9)


def test_desired_samples_from_poses_match_the_exact_derivatives():
    """Central differences of a closed-form trajectory's sampled poses give the leg
    velocities and accelerations the closed form gives, to (ωh)² relative."""
    geometry = GspGeometry.default()
    config = TrajectoryConfig(
        x=[Term(kind="sine", amplitude=0.03, frequency=1.0)],
        y=[Term(kind="sine", amplitude=0.02, frequency=0.8, phase=1.0)],
        roll=[Term(kind="sine", amplitude=0.05, frequency=0.6)],
        yaw=[Term(kind="sine", amplitude=0.05, frequency=0.5, phase=1.2)])
    h = 0.001
    exact = DesiredSamples.evaluate(PoseTrajectory(geometry, config), h, 1000)
    # The first sample needs the pose before t_0 (held there): compare from the second on.
    sampled = DesiredSamples.from_poses(geometry, np.vstack([exact.desired_pose,
                                                             exact.desired_pose[-1:]]), h)
    assert len(sampled.time) == len(exact.time)
    np.testing.assert_array_equal(sampled.time, exact.time)
    inner = slice(1, -1)
    np.testing.assert_allclose(sampled.desired_leg_lengths, exact.desired_leg_lengths,
                               rtol=0, atol=1e-14)
    for name in ("desired_leg_velocities", "desired_leg_accelerations"):
        got, want = getattr(sampled, name)[inner], getattr(exact, name)[inner]
        scale = np.max(np.abs(want))
        assert np.max(np.abs(got - want)) < 1e-5 * scale, name  # (ωh)²/6 = 6.6e-6 at 1 Hz
    with pytest.raises(ValueError, match="poses must be"):
        DesiredSamples.from_poses(geometry, exact.desired_pose[:2], h)
    with pytest.raises(ValueError, match="time_step"):
        DesiredSamples.from_poses(geometry, exact.desired_pose, 0.0)


def test_build_closed_loop_takes_desired_samples_and_checks_them():
    geometry = GspGeometry.default()
    scenario = ScenarioConfig(name="given", duration=0.01)
    poses = np.tile(np.r_[geometry.home_position, 1.0, 0.0, 0.0, 0.0], (13, 1))
    poses[:, 2] += np.linspace(0.0, 0.002, 13)
    desired = DesiredSamples.from_poses(geometry, poses, 0.001)  # 12: the run's 10 + 2
    loop = build_closed_loop(scenario, "pd", desired=desired)
    assert len(loop.desired.time) == 12
    np.testing.assert_array_equal(loop.desired.desired_pose, poses[:12])
    with pytest.raises(ValueError, match="the run needs 12"):
        build_closed_loop(scenario, "pd", desired=DesiredSamples.from_poses(
            geometry, poses[:12], 0.001))
    with pytest.raises(ValueError, match=r"t_k = k \* 0.001"):
        build_closed_loop(scenario, "pd", desired=DesiredSamples.from_poses(
            geometry, poses, 0.002))


# --- refusals -----------------------------------------------------------------------------

GOOD = "t,fx,fy,fz,wx,wy,wz\n0,0,0,9.81,0,0,0\n0.05,0.1,0,9.81,0,0,0.01\n0.1,0.2,0,9.81,0,0,0\n"


@pytest.mark.parametrize("text, message", [
    (GOOD.replace("wy,", ""), "missing column wy"),
    (GOOD.replace("0.1,0.2", "0.1,nan"), "column fx at line 4 is 'nan': not finite"),
    (GOOD.replace("0.1,0.2", "0.05,0.2"), "column t does not increase at line 4"),
    (GOOD.replace("0.1,0.2", "0.5,0.2"), "sample rate is below 10 Hz"),
])
def test_bad_motion_csv_is_one_line_refusal(tmp_path, capsys, text, message):
    csv = tmp_path / "bad.csv"
    csv.write_text(text)
    out = tmp_path / "out"
    assert main(["cue", str(csv), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("gsp-drake: error: motion file ") and message in err
    assert err.count("\n") == 1
    assert not (out / "cue.json").exists()


@pytest.mark.parametrize("text, message", [
    ("translational_gain: 0.3\n", "unknown field translational_gain"),
    ("tilt_limit_deg: 95\n", "CueingParameters.tilt_limit_deg = 95: must be in (0, 90)"),
    ("translational_scale: [0.2, 0.2]\n", "CueingParameters.translational_scale must be"),
    ("tilt_gain: true\n", "tilt_gain = True: must be a number"),
    ("a: &x 1\ntilt_gain: *x\n", "YAML aliases"),
    ("- 1\n", "must be a mapping"),
])
def test_bad_cueing_parameters_are_refused_by_name(tmp_path, capsys, text, message):
    csv = write_motion_csv(tmp_path / "m.csv", _motion(0.2))
    params = tmp_path / "cueing.yaml"
    params.write_text(text)
    assert main(["cue", str(csv), "--out", str(tmp_path / "out"), "--cueing",
                 str(params)]) == 2
    err = capsys.readouterr().err
    assert message in err and str(params) in err and err.count("\n") == 1


def test_a_cue_past_the_stroke_is_refused_with_the_remedy(tmp_path, capsys):
    t = np.arange(101) / 100.0
    samples = np.tile([0.0, 0.0, G, 0.0, 0.0, 0.0], (len(t), 1))
    samples[t >= 0.1, 0] = 8.0
    csv = write_motion_csv(tmp_path / "hard.csv", VehicleMotion.from_samples(t, samples))
    params = tmp_path / "big.yaml"
    params.write_text("translational_scale: 4.0\ntranslational_limit: 10.0\n")
    assert main(["cue", str(csv), "--out", str(tmp_path / "out"), "--cueing",
                 str(params)]) == 2
    err = capsys.readouterr().err
    assert "the cue leaves the platform's stroke" in err and "workspace_scale" in err


def test_a_diverged_cue_run_writes_its_status_and_exits_1(tmp_path, capsys, monkeypatch):
    """A user's controller that drives every leg out at the effort limit: the plant diverges
    (status diverged, exit 1), cue.json says so beside the signals up to then, and there is
    no perception. One that returns NaN from finite inputs is its own failure, one line."""
    (tmp_path / "rogue_cue_controllers.py").write_text(
        "import numpy as np\nfrom gsp_drake import LegController\n\n"
        "class FullForce(LegController):\n    uses_model = False\n\n"
        "    def forces(self, context, e1, e2):\n        return np.full(6, 2000.0)\n\n"
        "class NanController(LegController):\n    uses_model = False\n\n"
        "    def forces(self, context, e1, e2):\n        return np.full(6, np.nan)\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    csv = write_motion_csv(tmp_path / "m.csv", _motion(0.2))
    out = tmp_path / "out"
    assert main(["cue", str(csv), "--out", str(out), "--controller",
                 "rogue_cue_controllers:FullForce"]) == 1
    assert "the run diverged at t = " in capsys.readouterr().err
    metrics = json.loads((out / "cue.json").read_text())
    assert metrics["status"] == "diverged"
    assert "perceived" not in metrics and metrics["motion"] == "m"
    assert "time" in np.load(out / "cue.npz").files
    assert not list(out.glob("*.png"))
    assert main(["cue", str(csv), "--out", str(tmp_path / "nan"), "--controller",
                 "rogue_cue_controllers:NanController"]) == 1
    err = capsys.readouterr().err
    assert "failed at status 0" in err and "non-finite forces" in err
    assert len(err.strip().splitlines()) == 1


def test_motion_names_and_other_refusals(tmp_path, capsys):
    motion, name = resolve_motion("takeoff_roll")
    assert name == "takeoff_roll"
    np.testing.assert_array_equal(motion.samples, load_manoeuvre("takeoff_roll").samples)
    assert main(["cue", "no_such_manoeuvre", "--out", str(tmp_path)]) == 2
    assert "nor a shipped manoeuvre" in capsys.readouterr().err
    assert main(["cue", str(tmp_path / "absent.csv"), "--out", str(tmp_path)]) == 2
    assert "cannot read the motion file" in capsys.readouterr().err
    csv = write_motion_csv(tmp_path / "m.csv", _motion(0.2))
    assert main(["cue", str(csv), "--out", str(tmp_path), "--controller", "nope"]) == 2
    assert "nope" in capsys.readouterr().err
    assert COLUMNS == ("t", "fx", "fy", "fz", "wx", "wy", "wz")
