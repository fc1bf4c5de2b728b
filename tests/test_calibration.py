"""Kinematic calibration (gsp_drake.calibration.model, gsp-drake calibrate): the
identification Jacobian against finite differences, recovery of a known 'built' platform, the
gauge (what poses without rotation cannot identify, named), the noise model against the scatter
of repeated fits, planned poses against random ones, FK with leg reading offsets, and the
command's files and refusals."""

import dataclasses
import re
import shlex
from pathlib import Path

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
    ("few", r"6 distinct poses \(of 6 rows\): at least 10 are needed"),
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


# ---------------------------------------------------------------- issue 28: a first hour


GUIDE = Path(__file__).resolve().parents[1] / "docs" / "guides" / "calibration.md"


def _guide_commands() -> list[list[str]]:
    """The guide's ``gsp-drake calibrate`` commands, in order (continuation lines joined)."""
    text = GUIDE.read_text()
    blocks = re.findall(r"^```[^\n]*\n(.*?)^```", text, flags=re.S | re.M)
    commands = []
    for block in blocks:
        for line in block.replace("\\\n", " ").splitlines():
            if line.startswith("gsp-drake calibrate"):
                commands.append(shlex.split(line)[1:])
    return commands


def test_the_guide_runs_as_written(tmp_path, monkeypatch, capsys, geometry):
    """Each ``gsp-drake calibrate`` command of the guide, in order, in an empty folder: none
    needs a file the guide does not make; the drawn platform is written beside the
    measurements and is what the calibration recovers (to ~0.2 mm, with 10 µm noise)."""
    commands = _guide_commands()
    assert [c[1] for c in commands[:2]] == ["plan", "simulate"] and len(commands) >= 3
    monkeypatch.chdir(tmp_path)
    for argv in commands:
        assert main(argv) == 0, argv
    out = capsys.readouterr().out
    assert "wrote measurements_truth.yaml: the platform drawn" in out
    truth = GspGeometry.from_yaml(tmp_path / "measurements_truth.yaml")
    np.testing.assert_array_equal(
        truth.base_points,
        calibration.perturbed_geometry(geometry, np.random.default_rng(1)).base_points)
    calibrated = GspGeometry.from_yaml(tmp_path / "results" / "calibration" /
                                       "calibrated.yaml")
    error = calibration.parameters_of(calibrated) - calibration.parameters_of(truth)
    nominal = calibration.parameters_of(geometry) - calibration.parameters_of(truth)
    assert np.sqrt(np.mean(error ** 2)) < 0.1 * np.sqrt(np.mean(nominal ** 2))


def _exit_code(argv: list[str]) -> int:
    """``main(argv)``'s exit status, argparse's refusals (SystemExit) included."""
    try:
        return main(argv)
    except SystemExit as stop:
        return int(stop.code)


def test_simulate_draws_the_platform_from_build_errors(tmp_path, geometry, capsys):
    """--build-errors J,O --seed N: the platform perturbed_geometry draws with that seed,
    then the noise from the same generator; --truth and --build-errors exclusive, one
    required; --geometry only with --build-errors."""
    poses = tmp_path / "poses.csv"
    rng = np.random.default_rng(4)
    P = geometry.home_position + rng.uniform(-0.05, 0.05, (12, 3))
    Q = rpy_quaternion(*rng.uniform(-0.1, 0.1, (12, 3)).T)
    calibration_files.write_poses(poses, P, Q)
    _, P, Q = calibration_files.read_poses(poses)  # as the command reads them (normalised)
    out = tmp_path / "meas.csv"
    written = report.write_simulated_measurements(out, poses=poses, build_errors=(3e-3, 2e-3),
                                                  pose_std=1e-5, reading_std=1e-6, seed=9)
    assert written.truth_file == tmp_path / "meas_truth.yaml"
    rng = np.random.default_rng(9)
    truth = calibration.perturbed_geometry(geometry, rng, joint_error=3e-3, offset_error=2e-3)
    assert GspGeometry.from_yaml(written.truth_file) == truth
    noise = report.noise_model(truth, 1e-5, None, 1e-6)
    expected = calibration.simulate_measurements(truth, P, Q, noise=noise, rng=rng)
    np.testing.assert_array_equal(calibration_files.read_measurements(out).readings,
                                  expected.readings)
    # --truth as before: the noise drawn first from the seed's generator.
    plain = report.write_simulated_measurements(tmp_path / "m2.csv", poses=poses,
                                                truth=written.truth_file, seed=9,
                                                pose_std=1e-5, reading_std=1e-6)
    assert plain.truth_file is None and not (tmp_path / "m2_truth.yaml").exists()
    again = calibration.simulate_measurements(truth, P, Q, noise=noise,
                                              rng=np.random.default_rng(9))
    np.testing.assert_array_equal(plain.measurements.readings, again.readings)
    base = ["calibrate", "simulate", "--poses", str(poses), "--out", str(tmp_path / "m3.csv")]
    for extra, message in (
            ([], "one of the arguments --truth --build-errors is required"),
            (["--truth", "t.yaml", "--build-errors", "1e-3,1e-3"], "not allowed with"),
            (["--build-errors", "1e-3"], "must be JOINT_M,OFFSET_M"),
            (["--build-errors", "0.5,0"], "--build-errors must be two numbers in [0, 0.01]"),
            (["--truth", str(written.truth_file), "--geometry", "n.yaml"],
             "--geometry is the nominal --build-errors are drawn about")):
        assert _exit_code(base + extra) == 2
        err = capsys.readouterr().err
        assert message in err and len(err.splitlines()) == 1, err
    assert not (tmp_path / "m3.csv").exists()


def _campaign(truth, count, seed=0, *, box=0.05, angle=0.1):
    """``count`` noise-free measurements of ``truth`` at random poses about home."""
    rng = np.random.default_rng(seed)
    P = truth.home_position + rng.uniform(-box, box, (count, 3))
    Q = rpy_quaternion(*rng.uniform(-angle, angle, (count, 3)).T)
    return calibration.simulate_measurements(truth, P, Q)


@pytest.mark.parametrize("case, message", [
    ("every_row_twice", r"pose 13 \(t = 12\) repeats pose 1 \(t = 0\) \(0\.0 µm and 0\.0 µrad "
                        r"apart; 12 of the 24 rows repeat an earlier pose\): give each pose once"),
    ("two_poses_15_passes", r"2 distinct poses \(of 30 rows\): at least 10 are needed"),
    ("repeats_with_noise", r"pose 13 \(t = 12\) repeats pose 1 \(t = 0\) \(\d+\.\d µm and "),
    ("nine_poses", r"9 distinct poses \(of 9 rows\): at least 10 are needed"),
])
def test_repeated_or_too_few_distinct_poses_are_refused(tmp_path, geometry, truth, case,
                                                        message):
    """A pose given twice is refused (not merged: the user averages repeats), and fewer than
    10 distinct poses; a noisy repeat (10 µm, 20 µrad) is the same pose."""
    single = _campaign(truth, 9 if case == "nine_poses" else 12)
    if case == "two_poses_15_passes":
        index = np.tile([0, 1], 15)
    elif case == "nine_poses":
        index = np.arange(9)
    else:
        index = np.concatenate([np.arange(12), np.arange(12)])
    m = single.subset(index)
    m = calibration.Measurements(m.positions, m.quaternions, m.readings,
                                 np.arange(len(index), dtype=float))
    if case == "repeats_with_noise":
        noise = calibration.NoiseModel(1e-5, 2e-5, 1e-6)
        m = calibration.Measurements(*noise.perturb(m.positions, m.quaternions, m.readings,
                                                    np.random.default_rng(0)), m.times)
    path = tmp_path / "m.csv"
    calibration_files.write_measurements(path, m)
    with pytest.raises(InputError, match=message):
        report.calibrate_measurements(path, out=tmp_path / "out")
    assert not (tmp_path / "out").exists()


def test_held_out_poses_are_distinct_from_fitted_ones(geometry, truth):
    """The library's study refuses a hold-out that copies a fitted pose (check_measurements
    refuses every repeat; run_study, called directly, the copies it would validate on)."""
    m = _campaign(truth, 15)
    doubled = m.subset(np.concatenate([np.arange(15), np.arange(15)]))
    with pytest.raises(ValueError, match=r"held-out pose \d+ repeats fitted pose \d+ \(0\.0 µm"):
        report.run_study(geometry, doubled)
    study = report.run_study(geometry, m)
    assert not np.isin(study.holdout_index, study.fit_index).any()
    assert len(report.repeated_poses(m)) == 0


def test_spreadsheet_exports(tmp_path, truth):
    """A UTF-8 byte-order mark (Excel's "CSV UTF-8") is read; a ';'-separated export with
    comma decimals is named as such, in one line."""
    m = _campaign(truth, 12)
    path = tmp_path / "m.csv"
    calibration_files.write_measurements(path, m)
    text = path.read_text()
    path.write_bytes(b"\xef\xbb\xbf" + text.encode())
    read = calibration_files.read_measurements(path)
    np.testing.assert_array_equal(read.readings, m.readings)
    path.write_text(text.replace(",", ";").replace(".", ","))
    with pytest.raises(ValueError, match=r"^measurement file .*m\.csv: the header is one "
                                         r"column, 't;x;y;z;.*', separated by ';': the file "
                                         r"must be comma-separated, with decimal points"):
        calibration_files.read_measurements(path)
    path.write_text(text.replace(",", "\t"))
    with pytest.raises(ValueError, match="separated by tabs"):
        calibration_files.read_poses(path)


def test_plan_and_simulate_refuse_a_folder_as_out(tmp_path, capsys, truth):
    poses = tmp_path / "poses.csv"
    calibration_files.write_poses(poses, *_pose_arrays(_campaign(truth, 12)))
    for argv in (["calibrate", "plan", "--poses", "10", "--out", str(tmp_path)],
                 ["calibrate", "simulate", "--build-errors", "1e-3,1e-3", "--poses",
                  str(poses), "--out", str(tmp_path)]):
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert err.startswith(f"gsp-drake: error: --out {tmp_path} is a folder: give the "
                              "file to write") and len(err.splitlines()) == 1, err
    assert main(["calibrate", "plan", "--poses", "9", "--out", str(poses)]) == 2
    assert "--poses must be at least 10" in capsys.readouterr().err


def _pose_arrays(m):
    return m.positions, m.quaternions


def _thin_platform(geometry):
    """Table 1 with its platform joints shrunk to a 3.8 cm radius and home at 0.85 m: the home
    leg Jacobian's condition number 54.7, above the operating workspace's limit 50."""
    return dataclasses.replace(geometry, home_position=np.array([0.0, 0.0, 0.85]),
                               platform_points=geometry.platform_points * 0.07597031945,
                               stroke_limits=np.array([0.6, 1.5]))


def test_the_prediction_works_at_any_accepted_geometry(tmp_path, geometry):
    """A nominal whose home condition number (54.7) exceeds the workspace's limit (50): the
    study used to fit and then crash drawing the workspace poses; the prediction's workspace
    takes twice the home's limit; a workspace without any admissible pose falls back to the
    fitted poses, said so in report.md."""
    thin = _thin_platform(geometry)
    assert abs(thin.home_condition_number - 54.7) < 1e-3
    built = calibration.perturbed_geometry(thin, np.random.default_rng(1))
    rng = np.random.default_rng(0)
    P = thin.home_position + rng.uniform(-0.08, 0.08, (40, 3))
    Q = rpy_quaternion(*rng.uniform(-0.14, 0.14, (40, 3)).T)
    measured = calibration.simulate_measurements(built, P, Q)
    nominal = tmp_path / "thin.yaml"
    nominal.write_text(yaml.safe_dump(thin.to_dict()))
    path = tmp_path / "m.csv"
    calibration_files.write_measurements(path, measured)
    study = report.calibrate_measurements(path, out=tmp_path / "out", geometry=nominal)
    assert study.prediction["where"] == "workspace"
    assert study.prediction["workspace"]["max_condition"] == pytest.approx(
        2 * study.result.geometry.home_condition_number)
    assert np.isfinite(study.prediction["position_std_after_m_rms"])
    assert (tmp_path / "out" / "report.md").exists()
    closed = report.predict(study.result, workspace=report.Workspace(stroke_margin=1.0),
                            measured=measured.subset(study.fit_index))
    assert closed["where"] == "measured poses" and closed["poses"] == len(study.fit_index)
    study.prediction = closed
    assert "Over the 32 fitted poses (the operating workspace" in report.format_report(study)


def test_a_narrow_campaign_is_warned_of(geometry, truth, noise, plan):
    """40 poses in the ±8 cm, ±8° operating box: all 42 'identifiable' yet their standard
    deviations ~0.7 mm, 70x the tracker's 10 µm: a warning line (summary and report.md);
    none for 30 planned poses (6x)."""
    rng = np.random.default_rng(0)
    P = geometry.home_position + rng.uniform(-0.08, 0.08, (40, 3))
    Q = rpy_quaternion(*rng.uniform(-np.deg2rad(8), np.deg2rad(8), (40, 3)).T)
    m = calibration.simulate_measurements(truth, P, Q, noise=noise, rng=np.random.default_rng(7))
    study = report.run_study(geometry, m, noise=noise)
    assert study.result.identifiability.rank == 42
    warning = report.weak_span_warning(study.result)
    assert warning is not None and warning.startswith(
        "warning: the predicted parameter standard deviations are ")
    assert warning.endswith("x the stated measurement noise (10 µm): the poses span too "
                            "little: `gsp-drake calibrate plan`")
    assert warning in report.summary_text(study, "out").splitlines()
    assert f"**{warning}**" in report.format_report(study)
    m = calibration.simulate_measurements(truth, plan.positions, plan.quaternions, noise=noise,
                                          rng=np.random.default_rng(7))
    assert report.weak_span_warning(report.run_study(geometry, m, noise=noise).result) is None


# The fit before it was made faster (the Levenberg-Marquardt of commit 76138ee, 25
# iterations): θ - θ_nominal (µm) on the seeded study of
# test_the_fit_agrees_with_the_previous_one.
PREVIOUS_CHANGE_UM = [
    -621.1188689571045, 1759.8830428604551, -407.4669464383539, -1097.6104164729245,
    -885.7947397543642, 888.4966340498501, -2278.4210433281346, 2045.294896765748,
    -743.0533079972879, 127.11678085224922, -852.9829408622791, -66.29540462571582,
    1991.6958847377946, -367.6249461088024, 1302.0294901079365, -504.1118915757314,
    514.7000328737897, 1869.3021980787928, 876.5946396298851, 256.4557275481833,
    -301.4205768453529, -2009.337324157895, 1128.548873850832, 460.1346076327762,
    -906.596324845299, -1358.5356968799367, 1892.8904145305935, -1193.3090434051692,
    -733.6068114072169, 1067.9201219712108, -885.0633947361118, 112.08995994022031,
    -1450.597985402202, 597.2734962319757, 554.4117589579718, -823.7563588868735,
    -2204.4068319265198, 918.3444223868321, 1074.463186464647, 410.4543984186082,
    1747.730159592519, -823.4976093470818]


def test_the_fit_agrees_with_the_previous_one(geometry, truth, noise):
    """The faster fit (the rotations formed once, one batched SVD, the subspace alone between
    passes, a stop once a step promises < 1e-13 of the cost) gives the previous fit's
    parameters to 1e-10 m (1e-5 of their standard deviations), in far fewer iterations."""
    rng = np.random.default_rng(5)
    P = geometry.home_position + rng.uniform(-0.1, 0.1, (30, 3))
    Q = rpy_quaternion(*rng.uniform(-0.2, 0.2, (30, 3)).T)
    m = calibration.simulate_measurements(truth, P, Q, noise=noise, rng=np.random.default_rng(7))
    result = calibration.calibrate(geometry, m, noise=noise)
    assert result.converged and result.iterations <= 10
    np.testing.assert_allclose(result.change * 1e6, PREVIOUS_CHANGE_UM, rtol=0, atol=1e-4)
    assert result.standard_deviations.min() > 1e-5
