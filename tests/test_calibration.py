"""Kinematic calibration (gsp_drake.calibration.model, gsp-drake calibrate): the
identification Jacobian against finite differences, recovery of a known 'built' platform, the
gauge (what poses without rotation cannot identify, named), the noise model against the scatter
of repeated fits, planned poses against random ones, FK with leg reading offsets, and the
command's files and refusals."""

import dataclasses

import numpy as np
import pytest
import yaml

from gsp_drake import GspGeometry
from gsp_drake.calibration import files as calibration_files
from gsp_drake.calibration import model as calibration
from gsp_drake.calibration import plan as planning
from gsp_drake.calibration import report
from gsp_drake.cli import build_parser, main
from gsp_drake.errors import InputError
from gsp_drake.kinematics import ForwardKinematics
from gsp_drake.kinematics.poses import dual_quaternion, inverse_kinematics, rpy_quaternion
from gsp_drake.kinematics.rotations import quaternion_from_rotation_vector, quaternion_multiply

TRACKER_STD = 10e-6
READING_STD = 1e-6


@pytest.fixture(scope="module")
def truth(geometry):
    """Table 1 built with joint centres off by uniform ±2 mm and offsets ±1 mm (seeded)."""
    return calibration.perturbed_geometry(geometry, np.random.default_rng(1))


@pytest.fixture(scope="module")
def plan(geometry):
    return planning.plan_poses(geometry, 30, np.random.default_rng(0))


@pytest.fixture(scope="module")
def noise(geometry):
    return calibration.NoiseModel(
        TRACKER_STD, calibration.NoiseModel.default_orientation_std(TRACKER_STD, geometry),
        READING_STD)


def test_identification_jacobian_matches_finite_differences(truth, plan):
    theta = calibration.parameters_of(truth)
    P, Q = plan.positions[:7], plan.quaternions[:7]
    G = calibration.identification_jacobian(theta, P, Q)
    step = 1e-7
    numeric = np.empty_like(G)
    for j in range(calibration.PARAMETER_COUNT):
        d = np.zeros_like(theta)
        d[j] = step
        numeric[:, :, j] = (calibration.predicted_readings(theta + d, P, Q) -
                            calibration.predicted_readings(theta - d, P, Q)) / (2 * step)
    np.testing.assert_allclose(G, numeric, atol=1e-8)
    assert np.count_nonzero(G[0, 2]) == 7  # leg 3's row: its own 7 parameters only
    # The pose Jacobian (the noise model's): a small translation and rotation of the pose.
    J = calibration.pose_jacobian(theta, P, Q)
    for axis in range(6):
        d = np.zeros(6)
        d[axis] = step
        moved = []
        for sign in (1, -1):
            rotation = quaternion_from_rotation_vector(sign * d[3:])
            moved.append(calibration.predicted_readings(theta, P + sign * d[:3],
                                                        quaternion_multiply(rotation, Q)))
        np.testing.assert_allclose(J[:, :, axis], (moved[0] - moved[1]) / (2 * step),
                                   atol=1e-8)


def test_check_1_noise_free_recovery(geometry, truth, plan):
    """30 planned poses, no noise: all 42 identifiable, each recovered to 1e-9 m; held-out FK
    (offsets applied by FK) lands on the measured poses."""
    measured = calibration.simulate_measurements(truth, plan.positions, plan.quaternions)
    study = report.run_study(geometry, measured)
    result = study.result
    assert result.converged and result.identifiability.rank == 42
    assert result.identifiability.parameter_identifiable().all()
    error = np.abs(result.theta - calibration.parameters_of(truth))
    assert error.max() <= 1e-9, error.max()
    assert np.abs(result.residuals_after).max() < 1e-12
    np.testing.assert_allclose(result.geometry.leg_reading_offsets,
                               truth.leg_reading_offsets, atol=1e-9)
    after = study.validation["after"]
    assert after["fk_failures"] == 0 and after["position_max_m"] < 1e-9
    assert study.validation["before"]["position_rms_m"] > 1e-3
    assert plan.observability_index > 0.1 and plan.condition_number < 1e3


def test_gauge_without_rotation_names_the_free_directions(geometry, truth):
    """Poses at one orientation: each leg's joint pair moved together (3 directions per leg)
    is invisible; the fit leaves it at nominal, names it and fits the rest exactly."""
    rng = np.random.default_rng(3)
    P = geometry.home_position + rng.uniform(-0.08, 0.08, (20, 3))
    Q = np.tile([1.0, 0.0, 0.0, 0.0], (20, 1))
    measured = calibration.simulate_measurements(truth, P, Q)
    with pytest.raises(ValueError, match="all at one orientation"):
        report.check_measurements(measured, geometry)
    result = calibration.calibrate(geometry, measured)
    found = result.identifiability
    assert found.rank == 24 and len(found.unidentifiable) == 18
    assert sum("platform point 3 and base point 3 moved together along leg 3" in d.sentence
               for d in found.unidentifiable) == 1
    assert np.abs(result.residuals_after).max() < 1e-12
    N = found.unidentifiable_basis
    np.testing.assert_allclose(N.T @ result.change, 0.0, atol=1e-12)  # not fitted
    identifiable = found.parameter_identifiable()
    assert [calibration.parameter_names()[j] for j in np.flatnonzero(identifiable)] == \
        [f"leg {i} offset" for i in range(1, 7)]
    np.testing.assert_allclose(result.theta[identifiable],
                               calibration.parameters_of(truth)[identifiable], atol=1e-9)


def test_gauge_small_translations_name_offset_along_the_leg(geometry, truth):
    """Barely moving poses (±5 mm, no rotation): the offset is not told from a joint's
    position along its leg either ("leg 3 offset and platform point 3 along leg 3")."""
    rng = np.random.default_rng(3)
    P = geometry.home_position + rng.uniform(-0.005, 0.005, (30, 3))
    Q = np.tile([1.0, 0.0, 0.0, 0.0], (30, 1))
    result = calibration.calibrate(geometry, calibration.simulate_measurements(truth, P, Q))
    sentences = [d.sentence for d in result.identifiability.unidentifiable]
    assert result.identifiability.rank == 18
    assert any(s.startswith("leg 3 offset and platform point 3 along leg 3") for s in
               sentences), sentences


def test_check_2_noise_model_matches_the_scatter(geometry, truth, plan, noise):
    """Tracker 10 µm, readings 1 µm, 20 seeded repetitions (the script runs 50 with the
    factor 1.5): held-out pose error ≤ 3x the noise after, ≥ 1 mm before; predicted standard
    deviations within a factor 2 of the scatter, the errors' mean Mahalanobis square near 42
    (the covariance as a whole), the variance factor near 1."""
    fit, held = report.split(len(plan.positions), report.DEFAULT_HOLDOUT, 0)
    errors, predicted, after, before, factors, squares = [], [], [], [], [], []
    for seed in range(20):
        measured = calibration.simulate_measurements(truth, plan.positions, plan.quaternions,
                                                     noise=noise,
                                                     rng=np.random.default_rng(100 + seed))
        result = calibration.calibrate(geometry, measured.subset(fit), noise=noise)
        error = result.theta - calibration.parameters_of(truth)
        errors.append(error)
        squares.append(error @ np.linalg.pinv(result.covariance) @ error)
        predicted.append(result.standard_deviations)
        factors.append(result.variance_factor)
        validation = report.validate(result, geometry, measured.subset(held))
        after.append(validation["after"]["position_m"])
        before.append(validation["before"]["position_m"])
    ratio = np.median(predicted, axis=0) / np.std(errors, axis=0, ddof=1)
    assert 0.5 < ratio.min() and ratio.max() < 2.0, (ratio.min(), ratio.max())
    assert 0.75 < np.mean(squares) / 42 < 1.25
    assert 0.8 < np.mean(factors) < 1.2
    assert np.sqrt(np.mean(np.square(after))) <= 3 * TRACKER_STD
    assert np.min(before) >= 1e-3


def test_check_3_planned_poses_beat_random_ones(geometry, truth, plan, noise):
    """Against 5 random sets of 30 reachable poses from the same candidates' distribution:
    a higher O1 and a lower parameter error (RMS over 42 parameters, 3 noise seeds each)."""
    def parameter_error(P, Q):
        rms = []
        for seed in range(3):
            measured = calibration.simulate_measurements(
                truth, P, Q, noise=noise, rng=np.random.default_rng(seed))
            result = calibration.calibrate(geometry, measured, noise=noise)
            rms.append(np.sqrt(np.mean((result.theta - calibration.parameters_of(truth))
                                       ** 2)))
        return np.mean(rms)

    planned = parameter_error(plan.positions, plan.quaternions)
    theta = calibration.parameters_of(geometry)
    for seed in range(5):
        P, Q = planning.candidate_poses(geometry, 30, np.random.default_rng(10 + seed))
        random_o1 = calibration.identifiability(theta, P, Q).observability_index
        assert random_o1 < plan.observability_index
        assert parameter_error(P, Q) > planned


def test_fk_applies_leg_reading_offsets(geometry, poses):
    """true length = reading + offset, in ForwardKinematics and in the loop's LM path."""
    offsets = np.array([1e-3, -2e-3, 0.5e-3, 0.0, 3e-3, -1e-3])
    shifted = dataclasses.replace(geometry, leg_reading_offsets=offsets)
    position, quaternion = poses[0][:5], poses[1][:5]
    readings = inverse_kinematics(geometry, position, quaternion) - offsets
    result = ForwardKinematics(shifted, "home").solve(readings)
    assert result.converged.all()
    np.testing.assert_allclose(result.position, position, atol=1e-9)
    plain = ForwardKinematics(geometry, "home").solve(readings)
    assert np.max(np.linalg.norm(plain.position - position, axis=1)) > 1e-4
    lm = ForwardKinematics(shifted, "home").lm
    pose, status, rho = np.empty(7), np.empty(6), np.empty(8)
    assert lm.solve_into(readings[0], dual_quaternion(geometry.home_position,
                                                      geometry.home_quaternion),
                         pose, status, rho)
    np.testing.assert_allclose(pose[:3], position[0], atol=1e-9)
    # Encoders that read the extension (offset ~ the shortest length): readings <= 0 are
    # fine as long as the true lengths are positive.
    extension = dataclasses.replace(geometry, leg_reading_offsets=np.full(6, 1.3))
    readings = inverse_kinematics(geometry, position, quaternion) - 1.3
    assert (readings < 0).any()
    result = ForwardKinematics(extension, "home").solve(readings)
    np.testing.assert_allclose(result.position, position, atol=1e-9)
    with pytest.raises(ValueError, match=r"positive, got min .* \(reading \+ leg_reading"):
        ForwardKinematics(extension, "home").solve(np.full(6, -1.5))
    assert geometry.fingerprint() != shifted.fingerprint() and geometry != shifted
    with pytest.raises(ValueError, match="leg_reading_offsets must have shape"):
        GspGeometry(leg_reading_offsets=[0.0, 1.0])


def test_command_plan_simulate_calibrate(tmp_path, geometry, truth):
    truth_file = tmp_path / "truth.yaml"
    truth_file.write_text(yaml.safe_dump(truth.to_dict()))
    poses, measured, out = tmp_path / "poses.csv", tmp_path / "meas.csv", tmp_path / "out"
    for argv in (["calibrate", "plan", "--poses", "12", "--out", str(poses), "--candidates",
                  "400"],
                 ["calibrate", "simulate", "--truth", str(truth_file), "--poses", str(poses),
                  "--out", str(measured), "--pose-std", "1e-5", "--reading-std", "1e-6",
                  "--seed", "2"],
                 ["calibrate", str(measured), "--out", str(out), "--pose-std", "1e-5",
                  "--reading-std", "1e-6"]):
        assert main(argv) == 0
    assert poses.read_text().splitlines()[0] == ",".join(calibration_files.POSE_COLUMNS)
    assert measured.read_text().splitlines()[0] == ",".join(calibration_files.MEASUREMENT_COLUMNS)
    calibrated = GspGeometry.from_yaml(out / "calibrated.yaml")
    assert np.abs(calibrated.leg_reading_offsets - truth.leg_reading_offsets).max() < 1e-3
    assert np.abs(calibrated.base_points - geometry.base_points).max() > 1e-4
    text = (out / "report.md").read_text()
    for heading in ("## Residuals", "## Held-out validation", "## Identifiability",
                    "## Predicted pose error", "## Parameters", "leg 6 offset"):
        assert heading in text
    assert (out / "calibration.png").stat().st_size > 10_000


def test_parser_takes_a_file_or_a_sub_command():
    parser = build_parser()
    args = parser.parse_args(["calibrate", "m.csv", "--out", "d", "--holdout", "0.3"])
    assert (args.calibrate_command, args.measurements, args.holdout) == ("fit", "m.csv", 0.3)
    args = parser.parse_args(["calibrate", "plan", "--poses", "30", "--out", "p.csv"])
    assert (args.calibrate_command, args.poses, args.geometry) == ("plan", 30, None)
    args = parser.parse_args(["calibrate", "simulate", "--truth", "t.yaml", "--poses",
                              "p.csv", "--out", "m.csv", "--seed", "4"])
    assert (args.calibrate_command, args.seed) == ("simulate", 4)
    args = parser.parse_args(["calibrate", "fit", "plan", "--out", "d"])  # a file named plan
    assert args.measurements == "plan"
    for argv in (["calibrate", "m.csv"], ["calibrate", "plan", "--poses", "0", "--out", "p"],
                 ["calibrate", "m.csv", "--out", "d", "--holdout", "1.5"],
                 ["calibrate", "m.csv", "--out", "d", "--pose-std", "-1"],
                 ["calibrate", "simulate", "--truth", "t", "--poses", "p", "--out", "m",
                  "--seed", "-1"]):
        with pytest.raises(SystemExit) as stop:
            parser.parse_args(argv)
        assert stop.value.code == 2


def _write(path, header, rows):
    path.write_text("\n".join([",".join(header)] + [",".join(map(str, r)) for r in rows]))
    return path


@pytest.mark.parametrize("case, message", [
    ("missing", "missing column 'r6'"),
    ("nan", r"line 4, column r2 = nan: must be finite"),
    ("word", "line 3, column x: 'abc' is not a number"),
    ("few", "too few for the 42 parameters"),
    ("one_orientation", "all at one orientation"),
    ("quaternion", r"line 2: the quaternion \(qw, qx, qy, qz\) has norm 1\.09"),
    ("millimetres", "check units"),
])
def test_bad_measurement_files_are_refused_by_name(tmp_path, geometry, truth, case, message):
    rng = np.random.default_rng(0)
    count = 6 if case == "few" else 12
    P = geometry.home_position + rng.uniform(-0.05, 0.05, (count, 3))
    angles = np.zeros((count, 3)) if case == "one_orientation" else \
        rng.uniform(-0.1, 0.1, (count, 3))
    Q = rpy_quaternion(*angles.T)
    m = calibration.simulate_measurements(truth, P, Q)
    rows = np.column_stack([np.arange(count), m.positions, m.quaternions, m.readings])
    header = list(calibration_files.MEASUREMENT_COLUMNS)
    rows = rows.astype(object)
    if case == "missing":
        header, rows = header[:-1], rows[:, :-1]
    elif case == "nan":
        rows[2, 9] = "nan"
    elif case == "word":
        rows[1, 1] = "abc"
    elif case == "quaternion":
        rows[0, 4] = 1.1 * rows[0, 4]
    elif case == "millimetres":
        rows[:, 8:] = rows[:, 8:] * 1000
    path = _write(tmp_path / "m.csv", header, rows)
    with pytest.raises(InputError, match=message):
        report.calibrate_measurements(path, out=tmp_path / "out")
    assert not (tmp_path / "out").exists()


def test_the_command_refuses_in_one_line_naming_the_flag(tmp_path, capsys):
    assert main(["calibrate", str(tmp_path / "none.csv"), "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("gsp-drake: error: cannot read the measurement file")
    assert len(err.splitlines()) == 1
    # The library names its parameter, the command line the flag that sets it.
    one = _write(tmp_path / "one.csv", calibration_files.MEASUREMENT_COLUMNS,
                 [[0, 0, 0, 1.2, 1, 0, 0, 0, 1.3, 1.3, 1.3, 1.3, 1.3, 1.3]])
    with pytest.raises(InputError, match="^`orientation_std` alone leaves"):
        report.calibrate_measurements(one, out=tmp_path / "out", orientation_std=1e-4)
    assert main(["calibrate", str(one), "--out", str(tmp_path / "out"),
                 "--orientation-std", "1e-4"]) == 2
    assert capsys.readouterr().err == ("gsp-drake: error: --orientation-std alone leaves some "
                                       "residual combination without noise: give --pose-std "
                                       "or --reading-std as well\n")
    assert not (tmp_path / "out").exists()


def test_simulate_refuses_poses_beyond_the_stroke(tmp_path, geometry):
    poses = tmp_path / "poses.csv"
    calibration_files.write_poses(poses, np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 1.6]]),
                       np.tile([1.0, 0.0, 0.0, 0.0], (2, 1)))
    truth = tmp_path / "t.yaml"
    truth.write_text(yaml.safe_dump(geometry.to_dict()))
    with pytest.raises(InputError, match="^`poses` .*pose 2 needs leg 1 at .* outside the "
                                         "platform's stroke"):
        report.write_simulated_measurements(tmp_path / "m.csv", truth=truth, poses=poses)
    assert not (tmp_path / "m.csv").exists()


def test_plan_refuses_a_box_without_reachable_poses(tmp_path, capsys):
    with pytest.raises(InputError, match="^`translation` 3 / `rotation_deg` 25: .* too few "
                                         "admissible poses"):
        report.write_pose_plan(tmp_path / "p.csv", poses=10, translation=3.0)
    assert main(["calibrate", "plan", "--poses", "10", "--out", str(tmp_path / "p.csv"),
                 "--translation", "3"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("gsp-drake: error: --translation 3 / --rotation-deg 25: ")
    assert "too few admissible poses" in err and len(err.splitlines()) == 1
    assert main(["calibrate", "plan", "--poses", "501", "--out",
                 str(tmp_path / "p.csv")]) == 2
    assert "--poses 501 / --candidates 3000: at most 500 poses" in capsys.readouterr().err
    assert not (tmp_path / "p.csv").exists()
