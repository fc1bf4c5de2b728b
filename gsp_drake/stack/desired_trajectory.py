"""The desired leg trajectory of a scenario as a source Diagram of Drake primitives."""

import dataclasses
import math

import numpy as np
from pydrake.math import BsplineBasis
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import Demultiplexer, TrajectorySource
from pydrake.trajectories import BsplineTrajectory

from gsp_drake.errors import shorten
from gsp_drake.geometry import GspGeometry
from gsp_drake.kinematics.poses import inverse_kinematics
from gsp_drake.kinematics.trajectories import PoseTrajectory

PORTS = (("desired_leg_lengths", 6), ("desired_leg_velocities", 6),
         ("desired_leg_accelerations", 6), ("desired_pose", 7))


@dataclasses.dataclass
class DesiredSamples:
    """The desired trajectory at every step t_k = k h of a run (the exact closed-form values,
    ``PoseTrajectory.evaluate``, or a cueing filter's poses, ``from_poses``): leg lengths,
    velocities, accelerations (N, 6) and pose (N, 7: p, quaternion w-x-y-z)."""

    time: np.ndarray
    desired_leg_lengths: np.ndarray
    desired_leg_velocities: np.ndarray
    desired_leg_accelerations: np.ndarray
    desired_pose: np.ndarray

    @classmethod
    def evaluate(cls, trajectory: PoseTrajectory, time_step: float, steps: int
                 ) -> "DesiredSamples":
        """The closed-form values of ``trajectory`` at t_k = k ``time_step``, k = 0 ...
        ``steps``."""
        time = np.arange(steps + 1) * time_step  # as Drake's periodic events compute t_k
        values = [trajectory.evaluate(t) for t in time]
        return cls(time=time,
                   desired_leg_lengths=np.array([v[0] for v in values]),
                   desired_leg_velocities=np.array([v[1] for v in values]),
                   desired_leg_accelerations=np.array([v[2] for v in values]),
                   desired_pose=np.array([np.concatenate([v[3], v[4]]) for v in values]))

    @classmethod
    def from_poses(cls, geometry: GspGeometry, poses: np.ndarray, time_step: float
                   ) -> "DesiredSamples":
        """The desired samples of commanded poses sampled at every step (a motion-cueing
        filter's output): ``poses`` (N + 1, 7: p, unit quaternion w-x-y-z) at t_k = k h for k
        = 0 ... N, one step beyond the N samples returned (k = 0 ... N - 1). Leg lengths by
        inverse kinematics of ``geometry``; velocities and accelerations by central
        differences of those lengths, (r_{k+1} − r_{k−1}) / 2h and (r_{k+1} − 2 r_k +
        r_{k−1}) / h², with the pose held before t_0 (the filter starts from rest).

        Why central differences, not a spline or the filter's own rates: the filter's
        Diagram gives only its pose; its outputs are functions of its state (D = 0), so
        the pose of step k + 1 is known at step k, and these differences use nothing a
        real-time loop would not have at t_k (a cubic spline through all the samples makes
        every derivative depend on the whole future). They are exact to O(h²) where the
        pose is smooth ((ωh)²/6 relative: 7e-6 for a 1 Hz motion at 1 kHz); where it is
        not, at the corners of the tilt's rate limiter, they give the rate's jump as one
        step of acceleration, jump / h, where a spline's interpolant rings over the steps
        around it."""
        try:
            h = float(time_step)
        except (TypeError, ValueError):
            raise ValueError(f"time_step must be a number, got {shorten(time_step)}") \
                from None
        if not (math.isfinite(h) and h > 0):
            raise ValueError(f"time_step = {shorten(time_step)}: must be positive and finite")
        poses = np.asarray(poses, dtype=float)
        if poses.ndim != 2 or poses.shape[1] != 7 or len(poses) < 3:
            raise ValueError(f"poses must be (N + 1, 7) with N >= 2 (p, quaternion w-x-y-z "
                             f"at every step and one beyond), got shape {poses.shape}")
        lengths = inverse_kinematics(geometry, poses[:, :3], poses[:, 3:])  # checks them
        before = np.vstack([lengths[:1], lengths[:-2]])  # r_{k-1}, held before t_0
        now, after = lengths[:-1], lengths[1:]
        return cls(time=np.arange(len(now)) * h,  # as Drake's periodic events compute t_k
                   desired_leg_lengths=now.copy(),
                   desired_leg_velocities=(after - before) / (2.0 * h),
                   desired_leg_accelerations=(after - 2.0 * now + before) / (h * h),
                   desired_pose=poses[:-1].copy())

    def stacked(self) -> np.ndarray:
        """The samples side by side (N, 25), in ``PORTS``' order."""
        return np.hstack([getattr(self, name) for name, _ in PORTS])


def make_desired_trajectory(samples: DesiredSamples) -> Diagram:
    """r_g, ṙ_g, r̈_g and the desired pose at the run's steps, from Drake's ``TrajectorySource``
    of a first-order hold through the exact samples: at every step of the discrete loop it gives
    the closed-form values to the last bit, with no Python in the loop. (Between steps it
    interpolates; nothing in the discrete loop asks there.)

    .. pydrake_system::

        name: desired_trajectory
        output_ports:
        - desired_leg_lengths
        - desired_leg_velocities
        - desired_leg_accelerations
        - desired_pose
    """
    builder = DiagramBuilder()
    # A first-order hold as a degree-1 B-spline through the samples: the same values to the
    # last bit as PiecewisePolynomial.FirstOrderHold, at ~300 B a step instead of ~7.5 KB.
    knots = np.concatenate([samples.time[:1], samples.time, samples.time[-1:]])
    source = builder.AddNamedSystem("samples", TrajectorySource(BsplineTrajectory(
        BsplineBasis(2, knots), [row.reshape(-1, 1) for row in samples.stacked()])))
    split = builder.AddNamedSystem("split", Demultiplexer([size for _, size in PORTS]))
    builder.Connect(source.get_output_port(), split.get_input_port())
    for k, (name, _) in enumerate(PORTS):
        builder.ExportOutput(split.get_output_port(k), name)
    diagram = builder.Build()
    diagram.set_name("desired_trajectory")
    return diagram
