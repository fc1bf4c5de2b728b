"""The one leg Jacobian (gsp_drake.jacobian): what it maps, and that every part of the package
that needs it gets the same matrix from it."""

import numpy as np
import pytest

from gsp_drake.calibration import model as calibration
from gsp_drake.jacobian import leg_jacobian_rows, leg_jacobians
from gsp_drake.kinematics import design, inverse_kinematics, leg_jacobian, lm_kernels
from gsp_drake.kinematics.rotations import quaternion_from_rotation_vector, quaternion_multiply


def test_the_rows_map_the_twist_to_the_leg_rates(geometry, poses):
    # ṙ = J [v; ω] against central differences of the legs along the twist, ω in B.
    rng = np.random.default_rng(3)
    position, quaternion = poses[0][:20], poses[1][:20]
    twist = rng.normal(size=(20, 6))
    h = 1e-6

    def lengths_at(s):
        turned = quaternion_multiply(quaternion_from_rotation_vector(s * twist[:, 3:]),
                                     quaternion)
        return inverse_kinematics(geometry, position + s * twist[:, :3], turned)

    rates = (lengths_at(h) - lengths_at(-h)) / (2 * h)
    J = leg_jacobian(geometry, position, quaternion)
    np.testing.assert_allclose(np.einsum("nij,nj->ni", J, twist), rates, atol=1e-8)


def test_every_caller_gets_the_same_matrix(geometry, poses):
    position, quaternion = poses
    J = leg_jacobian(geometry, position, quaternion)
    kinematics = design.pose_kinematics(geometry, position, quaternion)
    np.testing.assert_array_equal(kinematics.jacobian, J)
    np.testing.assert_array_equal(kinematics.lengths, inverse_kinematics(geometry, position,
                                                                         quaternion))
    np.testing.assert_array_equal(
        calibration.pose_jacobian(calibration.parameters_of(geometry), position, quaternion), J)
    # Home: the geometry's own figure is the design module's, to the last bit.
    home = design.pose_kinematics(geometry, geometry.home_position, geometry.home_quaternion)
    assert geometry.home_condition_number == design.condition_numbers(home.jacobian)[0]
    # The compiled FK condition number (Gauss-Jordan) is the Frobenius one of the same J.
    pose = np.ascontiguousarray(np.column_stack([position, quaternion]))
    condition, inverse_norm = lm_kernels.leg_jacobian_conditions(
        pose, np.ascontiguousarray(geometry.base_points),
        np.ascontiguousarray(geometry.platform_points))
    np.testing.assert_allclose(condition, np.linalg.cond(J, "fro"), rtol=1e-10)
    np.testing.assert_allclose(inverse_norm, np.linalg.norm(np.linalg.inv(J), axis=(1, 2)),
                               rtol=1e-10)


def test_one_pose_and_a_batch_agree(geometry, poses):
    position, quaternion = poses[0][:5].reshape(5, 3), poses[1][:5]
    arms = design.pose_kinematics(geometry, position, quaternion).arms
    batch, batch_lengths = leg_jacobians(position.reshape(5, 1, 3), arms.reshape(5, 1, 6, 3),
                                         geometry.base_points)
    assert batch.shape == (5, 1, 6, 6) and batch_lengths.shape == (5, 1, 6)
    J, lengths = np.empty((6, 6)), np.empty(6)
    leg_jacobian_rows(position[2], arms[2], np.ascontiguousarray(geometry.base_points), J,
                      lengths)
    np.testing.assert_array_equal(J, batch[2, 0])
    np.testing.assert_array_equal(lengths, batch_lengths[2, 0])


def test_a_zero_length_leg_is_no_figure(geometry):
    # The platform joint on its base joint: non-finite rows (no exception from the compiled
    # kernel), an infinite condition number from the FK kernel.
    arms = geometry.base_points - geometry.home_position
    J, lengths = leg_jacobians(geometry.home_position, arms, geometry.base_points)
    assert np.all(lengths == 0) and not np.isfinite(J).any()
    platform = np.ascontiguousarray(arms)
    pose = np.concatenate([geometry.home_position, geometry.home_quaternion])
    assert lm_kernels.leg_jacobian_condition(pose, np.ascontiguousarray(geometry.base_points),
                                             platform) == (np.inf, np.inf)


@pytest.mark.parametrize("positions, arms, base, message", [
    (np.zeros(3), np.zeros((5, 3)), np.zeros((6, 3)), "share their batch shape"),
    (np.zeros((2, 3)), np.zeros((6, 3)), np.zeros((6, 3)), "share their batch shape"),
    (np.zeros(3), np.zeros((6, 3)), np.zeros((3, 6)), "base must have shape"),
])
def test_bad_shapes(positions, arms, base, message):
    with pytest.raises(ValueError, match=message):
        leg_jacobians(positions, arms, base)
