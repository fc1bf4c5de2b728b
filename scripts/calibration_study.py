"""The kinematic calibration's checks, with the figures the README quotes.

    python scripts/calibration_study.py [--repetitions 50] [--random-sets 20]

The platform: Table 1 built with joint centres moved by uniform ±2 mm and leg offsets ±1 mm
(seed 1); 30 poses planned for the nominal (seed 0); 20 % held out (seed 0).

1. No noise: every identifiable parameter's error (goal ≤ 1e-9 m).
2. Tracker 10 µm (orientation 10 µm / 0.5 m = 20 µrad), readings 1 µm, ``--repetitions``
   seeded draws: the held-out FK pose error after calibration (goal ≤ 3x the 10 µm) and
   before (goal ≥ 1 mm); each parameter's predicted standard deviation (median over the
   draws) against the scatter of its estimates (goal: within a factor 1.5); the errors' mean
   Mahalanobis square (42 if the covariance is right); the variance factor.
3. The planned poses against ``--random-sets`` sets of 30 random reachable poses (the
   planner's candidates' distribution), each calibrated on 10 noise draws: the RMS parameter
   error over the 42 parameters, O1, and the predicted pose error over the workspace.
"""

import argparse
import time

import numpy as np

from gsp_drake import GspGeometry
from gsp_drake.calibration import model as calibration
from gsp_drake.calibration import plan as planning
from gsp_drake.calibration import report

TRACKER_STD = 10e-6
READING_STD = 1e-6
POSES = 30


def check_1(nominal, truth, plan):
    measured = calibration.simulate_measurements(truth, plan.positions, plan.quaternions)
    study = report.run_study(nominal, measured)
    result = study.result
    identifiable = result.identifiability.parameter_identifiable()
    error = np.abs(result.theta - calibration.parameters_of(truth))[identifiable]
    print(f"1. no noise, {len(study.fit_index)} of {POSES} planned poses fitted: "
          f"{identifiable.sum()}/42 parameters identifiable (rank "
          f"{result.identifiability.rank}, condition number "
          f"{result.identifiability.condition_number:.4g}, O1 "
          f"{result.identifiability.observability_index:.4g}); largest error "
          f"{error.max():.2e} m (goal ≤ 1e-9 m) after {result.iterations} LM iterations; "
          f"held-out FK position error {study.validation['after']['position_max_m']:.2e} m "
          f"(nominal: {study.validation['before']['position_rms_m'] * 1e3:.3f} mm RMS)")
    return error.max() <= 1e-9


def check_2(nominal, truth, plan, noise, repetitions):
    fit, held = report.split(POSES, report.DEFAULT_HOLDOUT, 0)
    errors, predicted, squares, factors, after, before, orientation = [], [], [], [], [], \
        [], []
    prediction = None
    for seed in range(repetitions):
        measured = calibration.simulate_measurements(
            truth, plan.positions, plan.quaternions, noise=noise,
            rng=np.random.default_rng(100 + seed))
        result = calibration.calibrate(nominal, measured.subset(fit), noise=noise)
        error = result.theta - calibration.parameters_of(truth)
        errors.append(error)
        squares.append(error @ np.linalg.pinv(result.covariance) @ error)
        predicted.append(result.standard_deviations)
        factors.append(result.variance_factor)
        validation = report.validate(result, nominal, measured.subset(held))
        after.append(validation["after"]["position_m"])
        orientation.append(validation["after"]["orientation_rad"])
        before.append(validation["before"]["position_m"])
        if prediction is None:
            prediction = report.predict(result)
    ratio = np.median(predicted, axis=0) / np.std(errors, axis=0, ddof=1)
    after_rms = float(np.sqrt(np.mean(np.square(after))))
    tracker_only = np.sqrt(3) * TRACKER_STD
    print(f"2. tracker {TRACKER_STD * 1e6:g} µm / {noise.orientation_std * 1e6:.3g} µrad, "
          f"readings {READING_STD * 1e6:g} µm, {repetitions} draws, {len(held)} held-out "
          "poses each:")
    print(f"   held-out FK position error after: RMS {after_rms * 1e6:.2f} µm, max "
          f"{np.max(after) * 1e6:.2f} µm (goal RMS ≤ {3 * TRACKER_STD * 1e6:g} µm; the "
          f"tracker's own 3D error is {tracker_only * 1e6:.2f} µm RMS); orientation RMS "
          f"{np.sqrt(np.mean(np.square(orientation))) * 1e6:.2f} µrad")
    print(f"   before (nominal geometry): min {np.min(before) * 1e3:.3f} mm, RMS "
          f"{np.sqrt(np.mean(np.square(before))) * 1e3:.3f} mm (goal ≥ 1 mm)")
    print(f"   predicted std / scatter over the 42 parameters: {ratio.min():.3f} to "
          f"{ratio.max():.3f} (goal within 1/1.5 to 1.5), median {np.median(ratio):.3f}; "
          f"mean Mahalanobis square {np.mean(squares):.2f} (42 expected); variance factor "
          f"{np.mean(factors):.3f}")
    print(f"   parameter std: {np.min(np.median(predicted, axis=0)) * 1e6:.1f} to "
          f"{np.max(np.median(predicted, axis=0)) * 1e6:.1f} µm; predicted pose error over "
          f"the workspace after: position {prediction['position_std_after_m_rms'] * 1e6:.2f}"
          f" µm RMS (max {prediction['position_std_after_m_max'] * 1e6:.2f}), orientation "
          f"{prediction['orientation_std_after_rad_rms'] * 1e6:.2f} µrad RMS; the nominal's "
          f"{prediction['position_error_before_m_rms'] * 1e3:.3f} mm RMS")
    return (after_rms <= 3 * TRACKER_STD and np.min(before) >= 1e-3 and ratio.min() >= 1 / 1.5
            and ratio.max() <= 1.5)


def _parameter_error(nominal, truth, positions, quaternions, noise, draws):
    rms, prediction = [], None
    for seed in range(draws):
        measured = calibration.simulate_measurements(truth, positions, quaternions,
                                                     noise=noise,
                                                     rng=np.random.default_rng(500 + seed))
        result = calibration.calibrate(nominal, measured, noise=noise)
        rms.append(np.sqrt(np.mean((result.theta - calibration.parameters_of(truth)) ** 2)))
        if prediction is None:
            prediction = report.predict(result, poses=200)["position_std_after_m_rms"]
    return float(np.mean(rms)), prediction


def check_3(nominal, truth, plan, noise, random_sets, draws=10):
    theta = calibration.parameters_of(nominal)
    planned, planned_pose = _parameter_error(nominal, truth, plan.positions, plan.quaternions,
                                             noise, draws)
    errors, indices, poses = [], [], []
    for k in range(random_sets):
        P, Q = planning.candidate_poses(nominal, POSES, np.random.default_rng(1000 + k))
        error, pose = _parameter_error(nominal, truth, P, Q, noise, draws)
        errors.append(error)
        poses.append(pose)
        indices.append(calibration.identifiability(theta, P, Q).observability_index)
    beaten = sum(planned < e for e in errors)
    print(f"3. planned vs {random_sets} random sets of {POSES} reachable poses ({draws} noise "
          "draws each, all poses fitted):")
    print(f"   RMS parameter error: planned {planned * 1e6:.1f} µm; random "
          f"{np.min(errors) * 1e6:.1f} to {np.max(errors) * 1e6:.1f} µm (median "
          f"{np.median(errors) * 1e6:.1f}); the planned poses beat {beaten}/{random_sets}")
    print(f"   O1: planned {plan.observability_index:.4f}; random {np.min(indices):.4f} to "
          f"{np.max(indices):.4f}; predicted workspace position std: planned "
          f"{planned_pose * 1e6:.2f} µm, random median {np.median(poses) * 1e6:.2f} µm")
    return beaten == random_sets


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repetitions", type=int, default=50)
    parser.add_argument("--random-sets", type=int, default=20)
    args = parser.parse_args(argv)
    start = time.perf_counter()
    nominal = GspGeometry.default()
    truth = calibration.perturbed_geometry(nominal, np.random.default_rng(1))
    plan = planning.plan_poses(nominal, POSES, np.random.default_rng(0))
    noise = calibration.NoiseModel(
        TRACKER_STD, calibration.NoiseModel.default_orientation_std(TRACKER_STD, nominal),
        READING_STD)
    passed = [check_1(nominal, truth, plan),
              check_2(nominal, truth, plan, noise, args.repetitions),
              check_3(nominal, truth, plan, noise, args.random_sets)]
    print(f"checks 1-3: {', '.join('pass' if p else 'FAIL' for p in passed)} "
          f"({time.perf_counter() - start:.0f} s)")


if __name__ == "__main__":
    main()
