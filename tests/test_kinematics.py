import numpy as np
import pytest

from gsp_drake.kinematics import (
    ForwardKinematics,
    dual_quaternion,
    fk_quadratic_forms,
    inverse_kinematics,
    pose_from_dual_quaternion,
    rpy_quaternion,
)
from gsp_drake.kinematics.rotations import rotation_angle_between, rotation_matrix


def test_ik_matches_explicit_leg_vectors(geometry, poses):
    p, q = poses
    r = inverse_kinematics(geometry, p, q)
    assert r.shape == (200, 6)
    k = 7
    R = rotation_matrix(q[k])
    legs = p[k][:, None] + R @ geometry.platform_points.T - geometry.base_points.T
    np.testing.assert_allclose(r[k], np.linalg.norm(legs, axis=0), rtol=0, atol=1e-14)
    batched = inverse_kinematics(geometry, p.reshape(20, 10, 3), q.reshape(20, 10, 4))
    np.testing.assert_allclose(batched.reshape(200, 6), r)


def test_quadratic_forms_give_squared_leg_lengths(geometry, poses):
    p, q = poses
    rho = dual_quaternion(p, q)
    Q = fk_quadratic_forms(geometry)
    quad = 0.5 * np.einsum("ni,kij,nj->nk", rho, Q, rho)
    np.testing.assert_allclose(quad[:, :6], inverse_kinematics(geometry, p, q) ** 2, atol=1e-13)
    np.testing.assert_allclose(quad[:, 6], 1.0, atol=1e-14)
    np.testing.assert_allclose(quad[:, 7], 0.0, atol=1e-14)
    p_back, q_back = pose_from_dual_quaternion(rho)
    np.testing.assert_allclose(p_back, p, atol=1e-14)
    assert np.max(rotation_angle_between(q_back, q)) < 1e-7


@pytest.mark.parametrize("initializer", ["svr", "mlp", "home"])
def test_fk_round_trip_recovers_true_pose(geometry, poses, initializer):
    p, q = poses
    r = inverse_kinematics(geometry, p, q)
    fk = ForwardKinematics(geometry, initializer)
    batch = fk.solve(r)
    assert batch.converged.all()
    assert batch.residual.max() < 1e-10
    np.testing.assert_allclose(batch.position, p, atol=1e-9)
    assert np.max(rotation_angle_between(batch.quaternion, q)) < 1e-8
    for k in range(0, 200, 40):
        one = fk.solve(r[k])
        assert one.converged and one.residual < 1e-10
        np.testing.assert_allclose(one.position, p[k], atol=1e-9)
        np.testing.assert_allclose(one.position, batch.position[k], atol=1e-12)


def test_svr_guess_is_close_and_needs_few_iterations(geometry, poses):
    p, q = poses
    r = inverse_kinematics(geometry, p, q)
    fk = ForwardKinematics(geometry, "svr")
    guess_p, _ = pose_from_dual_quaternion(fk.initial_guess(r))
    assert np.sqrt(np.mean(np.sum((guess_p - p) ** 2, axis=1))) < 1e-3
    home = ForwardKinematics(geometry, "home").solve(r)
    svr = fk.solve(r)
    assert np.median(svr.iterations) < np.median(home.iterations)


def test_warm_start_takes_at_most_two_iterations(geometry):
    """A control loop at 1 kHz on a 1 Hz motion of a few cm and degrees: warm start from the
    previous step's pose."""
    fk = ForwardKinematics(geometry, "svr")
    t = np.arange(0, 0.5, 1e-3)
    p = geometry.home_position + np.column_stack([0.03 * np.sin(2 * np.pi * t),
                                                   0.02 * np.cos(2 * np.pi * t), 0.02 * t])
    q = rpy_quaternion(0.05 * np.sin(2 * np.pi * t), 0.03 * t, 0.04 * np.sin(np.pi * t))
    r = inverse_kinematics(geometry, p, q)
    previous = fk.solve(r[0])
    iterations = []
    for k in range(1, len(t)):
        result = fk.solve(r[k], initial_guess=dual_quaternion(previous.position,
                                                              previous.quaternion))
        assert result.converged
        iterations.append(int(result.iterations))
        previous = result
    np.testing.assert_allclose(previous.position, p[-1], atol=1e-9)
    assert np.median(iterations) <= 2


def test_unreachable_lengths_give_no_pose(geometry):
    fk = ForwardKinematics(geometry, "svr")
    r = np.array([0.2, 3.0, 0.2, 3.0, 0.2, 3.0])
    result = fk.solve(r)
    assert not result.converged
    assert np.isnan(result.position).all() and np.isnan(result.quaternion).all()
    assert result.residual > 1e-3
    batch = fk.solve(np.vstack([geometry.home_leg_lengths, r]))
    assert batch.converged.tolist() == [True, False]
    assert np.isnan(batch.position[1]).all() and np.isfinite(batch.position[0]).all()


@pytest.mark.parametrize("bad, message", [
    (np.ones(5), "shape"),
    (np.ones((2, 3, 6)), "shape"),
    (np.array([1.2, 1.2, np.nan, 1.2, 1.2, 1.2]), "finite"),
    (np.array([1.2, 1.2, np.inf, 1.2, 1.2, 1.2]), "finite"),
    (np.array([1.2, 1.2, -1.0, 1.2, 1.2, 1.2]), "positive"),
    (np.array([1.2, 1.2, 0.0, 1.2, 1.2, 1.2]), "positive"),
])
def test_bad_leg_lengths(geometry, bad, message):
    fk = ForwardKinematics(geometry, "home")
    with pytest.raises(ValueError, match=message):
        fk.solve(bad)


@pytest.mark.parametrize("position, quaternion, message", [
    ([0, 0, 1], [1, 0, 0], "quaternion must have shape"),
    ([0, 1], [1, 0, 0, 0], "position must have shape"),
    ([0, 0, 1], [1, 0.1, 0, 0], "unit"),
    ([0, 0, np.nan], [1, 0, 0, 0], "finite"),
])
def test_bad_pose(geometry, position, quaternion, message):
    with pytest.raises(ValueError, match=message):
        inverse_kinematics(geometry, position, quaternion)


def test_bad_initializer_and_guess(geometry):
    with pytest.raises(ValueError, match="unknown initializer"):
        ForwardKinematics(geometry, "neural")
    fk = ForwardKinematics(geometry, "home")
    with pytest.raises(ValueError, match="initial_guess"):
        fk.solve(geometry.home_leg_lengths, initial_guess=np.zeros(7))
