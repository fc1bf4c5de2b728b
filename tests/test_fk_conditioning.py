"""FK that knows when it is weak: the leg Jacobian's condition number and the error bound a
residual implies, a flag near singularities, and the assembly modes of one set of lengths."""

import numpy as np
import pytest

from gsp_drake import ForwardKinematics, inverse_kinematics
from gsp_drake.kinematics import dual_quaternion, leg_jacobian, rpy_quaternion


def test_condition_number_and_bound_of_a_solve(geometry, poses):
    fk = ForwardKinematics(geometry)
    p, q = poses
    r = inverse_kinematics(geometry, p[:50], q[:50])
    batch = fk.solve(r)
    J = leg_jacobian(geometry, p[:50], q[:50])
    np.testing.assert_allclose(batch.condition_number, np.linalg.cond(J, "fro"), rtol=1e-9)
    assert np.all(np.linalg.cond(J) <= batch.condition_number)  # Frobenius bounds the 2-norm
    assert not batch.ill_conditioned.any() and batch.condition_number.max() < 50
    single = fk.solve(r[0])
    assert single.condition_number == pytest.approx(batch.condition_number[0], rel=1e-12)
    # The bound on the pose error a residual implies: loosen the tolerance so that LM stops
    # early, and the true error stays within the first-order bound.
    loose = ForwardKinematics(geometry, "home", tolerance=1e-3, max_iterations=2)
    result = loose.solve(r[3])
    if result.converged and result.residual > 1e-9:
        error = np.linalg.norm(result.position - p[3])
        assert error <= 1.5 * result.pose_error_bound


def test_a_solve_near_a_singularity_is_flagged(geometry):
    # The platform in the plane of the base joints (z = 0): every leg is horizontal, nothing
    # resists a vertical push, J loses rank. Just above it the solve converges, flagged.
    fk = ForwardKinematics(geometry, "home")
    for height in (1e-4, 1e-5):
        p = np.array([0.0, 0.0, height])
        q = rpy_quaternion(0.0, 0.0, 0.02)
        result = fk.solve(inverse_kinematics(geometry, p, q),
                          initial_guess=dual_quaternion(p + [0, 0, 1e-7], q))
        assert result.converged
        assert result.ill_conditioned and result.condition_number > 1e4
        assert result.pose_error_bound > 1e3 * result.residual
        # There a residual of ~1e-13 m leaves the pose ~1e-8 m off: within the bound.
        assert np.linalg.norm(result.position - p) <= result.pose_error_bound


def test_every_real_assembly_mode_is_found_from_nearby_or_flagged(geometry):
    """The real postures of one set of leg lengths (found by LM from many random starts), then,
    from a guess close to each, FK returns that posture or flags it."""
    fk = ForwardKinematics(geometry, "home")
    r = geometry.home_leg_lengths + np.array([0.01, -0.02, 0.015, 0.0, 0.01, -0.01])
    rng = np.random.default_rng(0)
    postures = []
    for _ in range(1500):
        p = geometry.home_position + rng.normal(size=3) * 0.6
        q = rng.normal(size=4)
        result = fk.solve(r, initial_guess=dual_quaternion(p, q / np.linalg.norm(q)))
        if result.converged:
            x = np.concatenate([result.position, result.quaternion])
            if not any(np.abs(x - y).max() < 1e-6 for y in postures):
                postures.append(x)
    assert len(postures) >= 4  # this 6-6 platform has several real assembly modes here
    assert any(x[2] < 0 for x in postures) and any(x[2] > 0 for x in postures)  # mirrored
    flagged = 0
    for x in postures:
        guess = dual_quaternion(x[:3] + 1e-3 * rng.normal(size=3), x[3:])
        result = fk.solve(r, initial_guess=guess)
        found = np.concatenate([result.position, result.quaternion])
        assert result.converged
        assert np.abs(found - x).max() < 1e-6 or result.ill_conditioned
        flagged += bool(result.ill_conditioned)
    # Most are found outright: a solver that flagged every solve would pass the line above.
    assert flagged <= len(postures) // 2, (flagged, len(postures))


def test_the_estimator_reports_the_condition_in_its_status():
    from gsp_drake.simulation import build_closed_loop, load_scenario, simulate

    scenario = load_scenario("vertical_lift")
    scenario.duration = 0.1
    status = simulate(build_closed_loop(scenario, "finite_time_smc")).signals["fk_status"]
    assert status.shape[1] == 6
    assert np.all((status[:, 4] > 1) & (status[:, 4] < 50)) and not status[:, 5].any()
