import numpy as np
import pytest

from gsp_drake.kinematics import inverse_kinematics
from gsp_drake.kinematics.trajectories import PoseTrajectory, Term, TrajectoryConfig
from gsp_drake.simulation.scenarios import load_scenario


@pytest.fixture(scope="module")
def trajectory(geometry):
    return PoseTrajectory(geometry, load_scenario("complex_trajectory").trajectory)


def test_pose_and_lengths_match_drake_and_ik(geometry):
    """Channel values written out by hand, the rotation from Drake's RollPitchYaw, the lengths
    from IK: the compiled trajectory must agree with all three."""
    from pydrake.math import RollPitchYaw

    config = TrajectoryConfig(
        x=[Term("sine", 0.03, frequency=0.5, phase=0.2)],
        z=[Term("constant", 0.02), Term("ramp", 0.06, start=0.2, duration=0.8)],
        roll=[Term("sine", 0.05, frequency=0.6)],
        pitch=[Term("sine", 0.035, frequency=0.9, phase=0.7)],
        yaw=[Term("ramp", -0.04, start=0.0, duration=1.5)])
    trajectory = PoseTrajectory(geometry, config)
    for t in (0.0, 0.37, 1.0, 1.93):
        r, _, _, p, q = trajectory.evaluate(t)
        u = min(max((t - 0.2) / 0.8, 0.0), 1.0)
        v = min(t / 1.5, 1.0)
        smooth = lambda s: s ** 3 * (10 - 15 * s + 6 * s * s)  # noqa: E731
        p_expected = geometry.home_position + [0.03 * np.sin(np.pi * t + 0.2), 0.0,
                                               0.02 + 0.06 * smooth(u)]
        rpy = RollPitchYaw(0.05 * np.sin(1.2 * np.pi * t),
                           0.035 * np.sin(1.8 * np.pi * t + 0.7), -0.04 * smooth(v))
        q_expected = rpy.ToQuaternion().wxyz()
        np.testing.assert_allclose(p, p_expected, atol=1e-15)
        np.testing.assert_allclose(abs(q @ q_expected), 1.0, atol=1e-14)
        assert q[0] >= 0
        np.testing.assert_allclose(r, inverse_kinematics(geometry, p, q), atol=1e-14)


def test_derivatives_are_exact(trajectory):
    h = 1e-5
    for t in (0.2, 0.37, 0.9, 1.6, 1.93):
        r_dot, r_ddot = trajectory.evaluate(t)[1:3]
        fd1 = (trajectory.evaluate(t + h)[0] - trajectory.evaluate(t - h)[0]) / (2 * h)
        fd2 = (trajectory.evaluate(t + h)[1] - trajectory.evaluate(t - h)[1]) / (2 * h)
        np.testing.assert_allclose(r_dot, fd1, atol=1e-9)
        np.testing.assert_allclose(r_ddot, fd2, atol=1e-8)
        assert np.abs(r_ddot).max() > 0.01


def test_ramp_holds_after_its_end(geometry):
    tr = PoseTrajectory(geometry, TrajectoryConfig(z=[Term("ramp", 0.05, start=0.2,
                                                           duration=0.5)]))
    r0, r1 = tr.evaluate(0.1)[0], tr.evaluate(0.9)[0]
    np.testing.assert_allclose(r0, geometry.home_leg_lengths, atol=1e-15)
    assert np.all(r1 > r0)
    np.testing.assert_allclose(tr.evaluate(0.9)[1:3], 0.0, atol=1e-15)


def test_bad_terms_are_refused(geometry):
    with pytest.raises(ValueError, match=r"trajectory.roll\[0\]: duration must be positive"):
        PoseTrajectory(geometry, TrajectoryConfig(roll=[Term("ramp", 0.1, duration=0.0)]))
    with pytest.raises(ValueError, match="frequency must be >= 0"):
        PoseTrajectory(geometry, TrajectoryConfig(x=[Term("sine", 0.1, frequency=-1.0)]))
