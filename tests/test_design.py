"""The design tool on known answers: the workspace volume against an independent Monte Carlo
estimate, the home condition number and stiffness against a finite-difference Jacobian, the
singularity search on a known singular pose, a singular home refused, joint limits that shrink
the workspace, and the command."""

import json

import numpy as np
import pytest

from gsp_drake import GspGeometry, inverse_kinematics
from gsp_drake.cli import main
from gsp_drake.kinematics import design
from gsp_drake.kinematics.rotations import quaternion_from_rotation_vector, quaternion_multiply


def test_translation_volume_matches_an_independent_monte_carlo_estimate(geometry):
    grid = design.translation_grid(geometry, half_extent=0.6, points=61)
    volume = grid.reachable.sum() * grid.cell_volume
    rng = np.random.default_rng(11)
    t = rng.uniform(-0.6, 0.6, size=(200_000, 3))
    inside = design.reachable(geometry, geometry.home_position + t,
                              np.broadcast_to(geometry.home_quaternion, (len(t), 4)))
    estimate = inside.mean() * 1.2 ** 3
    assert volume == pytest.approx(estimate, rel=0.03)
    assert 0.01 < volume < 0.5


def _finite_difference_jacobian(geometry, position, quaternion, h=1e-6):
    """ṙ = J [v; ω] by central differences of inverse kinematics: independent of the code."""
    J = np.empty((6, 6))
    for k in range(6):
        step = np.zeros(6)
        step[k] = h
        r = []
        for sign in (1, -1):
            q = quaternion_multiply(quaternion_from_rotation_vector(sign * step[3:]), quaternion)
            r.append(inverse_kinematics(geometry, position + sign * step[:3], q))
        J[:, k] = (r[0] - r[1]) / (2 * h)
    return J


def test_home_condition_number_and_stiffness_against_finite_differences(geometry,
                                                                         other_geometry):
    for g in (geometry, other_geometry):
        J_fd = _finite_difference_jacobian(g, g.home_position, g.home_quaternion)
        J = design.pose_kinematics(g, g.home_position, g.home_quaternion).jacobian
        np.testing.assert_allclose(J[0], J_fd, atol=1e-7)
        assert design.condition_numbers(J)[0] == pytest.approx(np.linalg.cond(J_fd), rel=1e-6)
        # The platform stiffness Jᵀ k J: its smallest eigenvalue is k σ_min(J)².
        k = 2e5
        sigma_min = np.linalg.svd(J_fd, compute_uv=False)[-1]
        assert design.stiffness_min_eigenvalues(J, k)[0] == pytest.approx(k * sigma_min ** 2,
                                                                          rel=1e-6)


def test_force_capacity_of_a_single_direction_is_the_limiting_leg(geometry):
    J = design.pose_kinematics(geometry, geometry.home_position, geometry.home_quaternion)
    force, moment = design.force_capacities(J.jacobian, 1000.0, directions=[[0.0, 0.0, 1.0]])
    # Holding F along z needs leg forces J⁻ᵀ [0 0 F 0 0 0]: the most loaded leg reaches 1000 N.
    f = np.linalg.solve(J.jacobian[0].T, [0, 0, force[0], 0, 0, 0])
    assert np.abs(f).max() == pytest.approx(1000.0)
    assert force[0] > 1000.0  # six legs share a vertical load


def test_the_singularity_search_finds_the_flat_pose(geometry):
    # The platform in the plane of the base joints is singular (all legs horizontal). From
    # 3 cm above it the search finds a singular pose about 3 cm away.
    start = np.array([0.0, 0.0, 0.03])
    found = design.nearest_singular_pose(geometry, start, geometry.home_quaternion)
    assert found.condition_number > 1e8
    assert found.distance < 0.05


def test_a_singular_home_pose_is_refused(geometry):
    # Platform joints straight above the base joints: every leg vertical, nothing resists a
    # horizontal push.
    with pytest.raises(ValueError, match="home pose is singular"):
        GspGeometry(platform_points=geometry.base_points, home_position=[0, 0, 1.2],
                    stroke_limits=[1.0, 1.5])


def test_joint_limits_shrink_the_workspace(geometry):
    import dataclasses

    free = design.translation_grid(geometry, points=31)
    limited = design.translation_grid(
        dataclasses.replace(geometry, max_universal_angle_deg=10.0, max_ball_angle_deg=10.0,
                            min_leg_distance=0.05), points=31)
    assert limited.reachable.sum() < 0.9 * free.reachable.sum()
    assert not np.any(limited.reachable & ~free.reachable)
    with pytest.raises(ValueError, match="max_ball_angle_deg must be positive"):
        dataclasses.replace(geometry, max_ball_angle_deg=-1.0)


def test_the_workspace_command_writes_its_figures(tmp_path, capsys):
    assert main(["workspace", "--out", str(tmp_path)]) == 0
    data = json.loads((tmp_path / "workspace.json").read_text())
    for key in ("translation_volume_m3", "largest_sphere_radius_m",
                "largest_box_half_widths_m", "orientation_volume_rad3",
                "home_condition_number", "min_force_capacity_N",
                "min_stiffness_eigenvalue_N_per_m"):
        assert key in data
    r = data["largest_sphere_radius_m"]
    assert 0.05 < r < data["grid"]["translation_half_extent_m"]
    assert all(h >= r / np.sqrt(3) - 0.03 for h in data["largest_box_half_widths_m"])
    assert (tmp_path / "workspace_slices.png").stat().st_size > 20_000
    assert "<html" in (tmp_path / "workspace.html").read_text()[:2000].lower()


def test_the_workspace_command_on_a_users_yaml_geometry(tmp_path, other_geometry):
    import yaml

    path = tmp_path / "mine.yaml"
    path.write_text(yaml.safe_dump(other_geometry.to_dict()))
    assert main(["workspace", "--geometry", str(path), "--out", str(tmp_path / "out")]) == 0
    mine = json.loads((tmp_path / "out" / "workspace.json").read_text())
    table1 = design.translation_grid(GspGeometry.default())
    assert mine["translation_volume_m3"] != pytest.approx(
        table1.reachable.sum() * table1.cell_volume, rel=0.05)  # another platform, another space
    assert mine["home_condition_number"] > 1


def test_an_orthogonal_platform_against_its_closed_form():
    """Legs in pairs along x, y and z, attached at ±d on the platform's other axes: the
    translational and rotational parts decouple, JᵀJ = diag(2, 2, 2, 2d², 2d², 2d²), so the
    condition number is 1/d (d < 1) and the stiffness's smallest eigenvalue 2 k d²."""
    d, length = 0.5, 1.0
    home = np.array([0.0, 0.0, 1.0])
    directions = np.array([[1, 0, 0], [1, 0, 0], [0, 1, 0], [0, 1, 0], [0, 0, 1], [0, 0, 1]],
                          float)
    platform = np.array([[0, d, 0], [0, -d, 0], [0, 0, d], [0, 0, -d], [d, 0, 0], [-d, 0, 0]])
    base = home + platform - length * directions
    geometry = GspGeometry(base_points=base, platform_points=platform, home_position=home,
                           stroke_limits=[0.8, 1.3])
    J = design.pose_kinematics(geometry, home, geometry.home_quaternion).jacobian
    np.testing.assert_allclose(J[0].T @ J[0], np.diag([2, 2, 2, 2 * d * d, 2 * d * d,
                                                       2 * d * d]), atol=1e-12)
    assert design.condition_numbers(J)[0] == pytest.approx(1 / d, rel=1e-12)
    k = 3e5
    assert design.stiffness_min_eigenvalues(J, k)[0] == pytest.approx(2 * k * d * d, rel=1e-12)
