"""What calibration buys in the loop: the simulated plant is a "built" platform (Table 1 with
joint centres moved by uniform ±2 mm and leg-reading offsets ±1 mm, seeded), and the FK
estimator and the controllers' model use (a) the nominal geometry, (b) the geometry
calibrated from 30 planned poses measured with tracker noise 10 µm / 20 µrad and reading noise
1 µm, (c) the true one (the floor). Case 2 with the proposed controller.

    python scripts/calibration_in_loop.py [--seed 1] [--controller finite_time_smc]

Prints, per model geometry: the platform's true pose error against the desired pose over the
final second (RMS and max position, max orientation), the FK estimate's position error
against the true pose, and the leg-space tracking error the controller sees.
"""

import argparse

import numpy as np

from gsp_drake import GspGeometry
from gsp_drake.calibration import model as calibration
from gsp_drake.calibration import plan as planning
from gsp_drake.kinematics.rotations import quaternion_conjugate, quaternion_multiply
from gsp_drake.metrics import run_metrics
from gsp_drake.simulation import build_closed_loop, load_scenario, simulate


def pose_errors(signals, final_window=1.0):
    """(RMS, max) position error (m) and max orientation error (rad) of the true platform
    against the desired pose over the final window."""
    t = signals["time"]
    final = t >= t[-1] - final_window + 1e-9
    desired = signals["desired_pose"][final]
    p_err = np.linalg.norm(signals["true_position"][final] - desired[:, :3], axis=1)
    q_rel = quaternion_multiply(quaternion_conjugate(desired[:, 3:]),
                                signals["true_quaternion"][final])
    angle = 2 * np.arcsin(np.clip(np.linalg.norm(q_rel[:, 1:], axis=1), 0, 1))
    return float(np.sqrt(np.mean(p_err ** 2))), float(p_err.max()), float(angle.max())


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--controller", default="finite_time_smc")
    args = parser.parse_args()
    rng = np.random.default_rng(args.seed)
    nominal = GspGeometry.default()
    truth = calibration.perturbed_geometry(nominal, rng)
    plan = planning.plan_poses(nominal, 30, rng)
    noise = calibration.NoiseModel(
        position_std=1e-5, orientation_std=calibration.NoiseModel.default_orientation_std(
            1e-5, nominal), reading_std=1e-6)
    measured = calibration.simulate_measurements(truth, plan.positions, plan.quaternions,
                                                 noise=noise, rng=rng)
    fitted = calibration.calibrate(nominal, measured, noise=noise)
    scenario = load_scenario("complex_trajectory")
    print(f"Case 2, {args.controller}; the plant is the built platform (seed {args.seed}); "
          f"calibrated from 30 planned poses ({fitted.iterations} LM iterations)")
    print("| model geometry | pose error, final s: RMS (mm) | max (mm) | max orientation (°) | "
          "max FK position error (mm) | true leg lengths vs the model's desired ones (m) |")
    print("|---|---|---|---|---|---|")
    for label, model in (("nominal", nominal), ("calibrated", fitted.geometry),
                         ("true (floor)", truth)):
        loop = build_closed_loop(scenario, args.controller, geometry=model,
                                 plant_geometry=truth, with_estimator=True)
        metrics, signals = run_metrics(simulate(loop))
        rms, worst, angle = pose_errors(signals)
        fk = metrics["max_fk_position_error_m"]
        print(f"| {label} | {rms * 1e3:.3f} | {worst * 1e3:.3f} | {np.degrees(angle):.4f} | "
              f"{fk * 1e3:.3f} | {np.mean(metrics['average_tracking_error_m']):.2e} |")


if __name__ == "__main__":
    main()
