"""Batch inverse kinematics and leg Jacobians over a million poses (median of 5), and the
condition numbers of those Jacobians.

    python scripts/workspace_benchmark.py [--poses 1000000]
"""

import argparse
import time

import numpy as np

from gsp_drake import GspGeometry
from gsp_drake.kinematics import design, rpy_quaternion


def main():
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--poses", type=int, default=1_000_000)
    args = parser.parse_args()
    geometry = GspGeometry.default()
    rng = np.random.default_rng(0)
    positions = geometry.home_position + rng.uniform(-0.1, 0.1, (args.poses, 3))
    angles = rng.uniform(-0.15, 0.15, (args.poses, 3))
    quaternions = rpy_quaternion(angles[:, 0], angles[:, 1], angles[:, 2])
    times, condition_times = [], []
    for _ in range(5):
        start = time.perf_counter()
        kinematics = design.pose_kinematics(geometry, positions, quaternions)
        times.append(time.perf_counter() - start)
    for _ in range(3):
        start = time.perf_counter()
        design.condition_numbers(kinematics.jacobian)
        condition_times.append(time.perf_counter() - start)
    print(f"{args.poses} poses: IK and leg Jacobians {np.median(times):.2f} s (median of 5; "
          f"runs {', '.join(f'{t:.2f}' for t in times)}); their condition numbers "
          f"{np.median(condition_times):.2f} s")


if __name__ == "__main__":
    main()
