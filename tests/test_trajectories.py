import numpy as np
import pytest

from gsp_drake.kinematics import inverse_kinematics
from gsp_drake.scenarios import load_scenario
from gsp_drake.trajectories import PoseTrajectory, Term, TrajectoryConfig


@pytest.fixture(scope="module")
def trajectory(geometry):
    return PoseTrajectory(geometry, load_scenario("complex_trajectory").trajectory)


def test_compiled_equals_reference_and_ik(trajectory, geometry):
    from pydrake.math import RotationMatrix

    for t in (0.0, 0.37, 1.0, 1.93):
        r, r_dot, r_ddot, p, q = trajectory.evaluate(t)
        ref = trajectory.legs(t)
        np.testing.assert_allclose(r, ref[0], atol=1e-14)
        np.testing.assert_allclose(r_dot, ref[1], atol=1e-14)
        np.testing.assert_allclose(r_ddot, ref[2], atol=1e-13)
        p_ref, R, *_ = trajectory.pose(t)
        np.testing.assert_allclose(p, p_ref, atol=1e-15)
        np.testing.assert_allclose(np.abs(q @ RotationMatrix(R).ToQuaternion().wxyz()), 1.0,
                                   atol=1e-14)
        np.testing.assert_allclose(r, inverse_kinematics(geometry, p, q), atol=1e-14)


def test_derivatives_are_exact(trajectory):
    h = 1e-5
    for t in (0.2, 0.9, 1.6):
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
