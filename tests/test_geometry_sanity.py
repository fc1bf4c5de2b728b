"""Geometry sanity everywhere (issue 14): a near-singular home pose is refused by GspGeometry
itself (so by every command), the workspace report gives no round-off figure without saying
so, and the Context setters check what the scenario YAML checks."""

import dataclasses
import json

import numpy as np
import pytest
import yaml

from gsp_drake import GspGeometry
from gsp_drake.cli import main
from gsp_drake.geometry import HOME_CONDITION_LIMIT, min_leg_distances
from gsp_drake.kinematics import design
from gsp_drake.paper import workspace_report
from gsp_drake.simulation import build_closed_loop, load_scenario
from gsp_drake.simulation.scenarios import DisturbanceConfig


def _micro_platform(geometry):
    """Table 1 with its platform joints on a 1 µm circle (the user's degenerate platform)."""
    return geometry.platform_points * (1e-6 / 0.5)


def _home_condition(base, platform, home):
    """The home leg Jacobian's 2-norm condition number, written out here: rows [u_i, b_i x u_i]."""
    legs = home + platform - base
    u = legs / np.linalg.norm(legs, axis=1, keepdims=True)
    return np.linalg.cond(np.hstack([u, np.cross(platform, u)]))


def _orthogonal_platform(d):
    """Legs in pairs along x, y, z attached at ±d: JᵀJ = diag(2, 2, 2, 2d², 2d², 2d²), so the
    home condition number is exactly 1/d (d < 1)."""
    home = np.array([0.0, 0.0, 1.0])
    directions = np.array([[1, 0, 0], [1, 0, 0], [0, 1, 0], [0, 1, 0], [0, 0, 1], [0, 0, 1]],
                          float)
    platform = np.array([[0, d, 0], [0, -d, 0], [0, 0, d], [0, 0, -d], [d, 0, 0], [-d, 0, 0]])
    return dict(base_points=home + platform - directions, platform_points=platform,
                home_position=home, stroke_limits=[0.8, 1.3])


def test_a_platform_on_a_1_um_circle_is_refused_naming_its_condition_number(geometry):
    platform = _micro_platform(geometry)
    condition = _home_condition(geometry.base_points, platform, geometry.home_position)
    assert condition == pytest.approx(2.14e6, rel=0.01)  # the user's report: 2.1e6
    expected = f"condition number {condition:.4g} exceeds the limit {HOME_CONDITION_LIMIT:.0e}"
    with pytest.raises(ValueError, match=expected.replace("+", r"\+")):
        GspGeometry(platform_points=platform)
    # Every way to a geometry goes through the same check.
    with pytest.raises(ValueError, match="home pose is singular or nearly so"):
        dataclasses.replace(geometry, platform_points=platform)


def test_the_limit_is_a_limit_on_the_reported_condition_number():
    under, over = 1 / 9990, 1 / 10010
    accepted = GspGeometry(**_orthogonal_platform(under))
    assert accepted.home_condition_number == pytest.approx(9990, rel=1e-9)
    # ... the number `gsp-drake workspace` reports as home_condition_number.
    J = design.pose_kinematics(accepted, accepted.home_position,
                               accepted.home_quaternion).jacobian
    assert design.condition_numbers(J)[0] == pytest.approx(accepted.home_condition_number,
                                                           rel=1e-12)
    assert accepted.with_mass_scale(2.0).home_condition_number == pytest.approx(9990, rel=1e-9)
    with pytest.raises(ValueError, match=r"condition number 1\.001e\+04 exceeds the limit 1e\+04"):
        GspGeometry(**_orthogonal_platform(over))


def test_shipped_and_test_geometries_are_well_inside_the_limit(geometry, other_geometry):
    for g in (geometry, other_geometry, GspGeometry(**_orthogonal_platform(0.5))):
        assert g.home_condition_number == pytest.approx(
            _home_condition(g.base_points, g.platform_points, g.home_position), rel=1e-12)
        assert g.home_condition_number < 10
    assert geometry.home_condition_number == pytest.approx(3.18, abs=0.005)


def test_a_home_pose_closer_than_min_leg_distance_is_refused(geometry):
    home = float(min_leg_distances(geometry.base_points,
                                          geometry.home_position + geometry.platform_points)[0])
    assert 0.01 < home < 0.5
    assert dataclasses.replace(geometry, min_leg_distance=0.9 * home).min_leg_distance < home
    with pytest.raises(ValueError, match=r"min_leg_distance = 5 m: two legs' axes come within "):
        dataclasses.replace(geometry, min_leg_distance=5.0)


def _degenerate_file(tmp_path, geometry):
    path = tmp_path / "degenerate.yaml"
    path.write_text(yaml.safe_dump({"platform_points": _micro_platform(geometry).tolist()}))
    return path


def test_a_degenerate_geometry_file_is_refused_naming_the_file(tmp_path, geometry):
    path = _degenerate_file(tmp_path, geometry)
    with pytest.raises(ValueError) as refused:
        GspGeometry.from_yaml(path)
    assert str(refused.value).startswith(f"geometry file {path}: the home pose is singular or "
                                         "nearly so: its leg Jacobian condition number 2.137e+06 "
                                         "exceeds the limit 1e+04")


def test_the_workspace_command_refuses_a_degenerate_geometry_in_one_line(tmp_path, capsys,
                                                                        geometry):
    path = _degenerate_file(tmp_path, geometry)
    out = tmp_path / "out"
    assert main(["workspace", "--geometry", str(path), "--out", str(out)]) == 2
    captured = capsys.readouterr()
    assert captured.err.count("\n") == 1, captured.err
    assert captured.err.startswith(f"gsp-drake: error: geometry file {path}: the home pose is "
                                   "singular or nearly so")
    assert "condition number 2.137e+06 exceeds the limit 1e+04" in captured.err
    assert not out.exists()  # refused before anything is written


@pytest.fixture(scope="module")
def table1_report(geometry):
    return workspace_report.analyse(geometry)[0]


def test_the_table1_report_has_no_negative_figure_and_no_warnings(table1_report):
    assert table1_report["warnings"] == []
    assert table1_report["min_stiffness_eigenvalue_N_per_m"] == pytest.approx(6.42e4, rel=0.01)
    assert table1_report["orientation_volume_rad3"] == pytest.approx(1.03, rel=0.01)
    assert table1_report["nearest_singular_pose_to_home"]["condition_number"] > 1e8
    json.dumps(table1_report, allow_nan=False)  # what workspace.json is written with


def test_round_off_eigenvalues_are_clamped_and_flagged_and_real_negatives_refused():
    rng = np.random.default_rng(3)
    Q, _ = np.linalg.qr(rng.normal(size=(6, 6)))
    spectrum = np.array([-1e-4, 1.0, 2.0, 3.0, 4.0, 3e6])  # -1e-4: 3e-11 of the largest
    K = Q @ np.diag(spectrum) @ Q.T
    K = (K + K.T) / 2
    assert np.linalg.eigvalsh(K)[0] < 0  # what the report used to print
    values, clamped = design.psd_eigenvalues(np.stack([K, np.eye(6)]))
    assert values[0, 0] == 0.0 and clamped.tolist() == [True, False]
    np.testing.assert_allclose(values[0, 1:], spectrum[1:], rtol=1e-6)
    np.testing.assert_array_equal(values[1], np.ones(6))
    spectrum[0] = -1.0  # 3e-7 of the largest: no round-off, not a stiffness
    with pytest.raises(ValueError, match="matrix 0 is not positive semi-definite"):
        design.psd_eigenvalues(Q @ np.diag(spectrum) @ Q.T)


def test_a_singular_pose_has_zero_stiffness_and_capacity_not_round_off(geometry):
    # The flat pose (platform in the base plane): every leg horizontal, nothing holds z.
    flat = design.pose_kinematics(geometry, [0.0, 0.0, 0.0], geometry.home_quaternion).jacobian
    home = design.pose_kinematics(geometry, geometry.home_position,
                                  geometry.home_quaternion).jacobian
    J = np.concatenate([flat, home])
    assert design.numerically_singular(J).tolist() == [True, False]
    _, clamped = design.psd_eigenvalues(design.stiffness_matrices(J, 1e6))
    assert clamped.tolist() == [True, False]
    stiffness = design.stiffness_min_eigenvalues(J, 1e6)
    assert stiffness[0] == 0.0 and stiffness[1] > 6e4
    force, moment = design.force_capacities(J, 2000.0)
    assert force[0] == 0.0 and moment[0] == 0.0 and force[1] > 1000.0


def test_a_report_near_the_limit_flags_its_round_off_and_singular_regions(geometry):
    near = GspGeometry(platform_points=geometry.platform_points * (2.3e-4 / 0.5))
    assert 9e3 < near.home_condition_number < HOME_CONDITION_LIMIT
    summary = workspace_report.analyse(near, capacity_poses=400)[0]
    assert summary["min_stiffness_eigenvalue_N_per_m"] == 0.0
    flagged = {w.split(":")[0] for w in summary["warnings"]}
    assert "min_stiffness_eigenvalue_N_per_m" in flagged
    assert "orientation_volume_rad3" in flagged  # all of ±60° "reachable": a bound, singular
    assert any("near-singular poses" in w for w in summary["warnings"])
    json.dumps(summary, allow_nan=False)


@pytest.fixture(scope="module")
def loop():
    scenario = load_scenario("vertical_lift")
    scenario.duration = 0.1
    return build_closed_loop(scenario, "pd")


def test_set_mass_scale_takes_the_range_of_the_scenario_file(loop):
    context = loop.default_context()
    scenario = load_scenario("vertical_lift")
    scenario.uncertainty.mass_scale = 1e6
    with pytest.raises(ValueError) as from_yaml:
        scenario.validate()
    assert str(from_yaml.value).endswith("mass_scale = 1000000.0: must be in (0, 10]")
    for bad, why in ((1e6, r"must be in \(0, 10\]"), (0, r"must be in \(0, 10\]"),
                     (-1.0, r"must be in \(0, 10\]"), (np.nan, "must be a finite number"),
                     ("2", "must be a finite number"), (True, "must be a finite number")):
        with pytest.raises(ValueError, match=rf"set_mass_scale: scale = .*: {why}"):
            loop.set_mass_scale(context, bad)
    assert loop.mass_scale(context) == pytest.approx(1.2)  # nothing was changed
    loop.set_mass_scale(context, 10)
    assert loop.mass_scale(context) == pytest.approx(10.0, rel=1e-12)


def test_set_config_checks_what_the_scenario_checks(loop):
    context = loop.default_context()
    before = loop.disturbance.wrench_at(context, [0.0])
    for bad, field, shown in ((DisturbanceConfig(force=[np.nan, 0.0, 0.0]), "force",
                               "[nan, 0.0, 0.0]"),
                              (DisturbanceConfig(torque=[1.0, 2.0]), "torque", "[1.0, 2.0]"),
                              (DisturbanceConfig(force=np.array([0.0, np.inf, 1.0])), "force",
                               "[0.0, inf, 1.0]")):
        message = f"disturbance.{field} = {shown}: must be 3 finite numbers"
        with pytest.raises(ValueError) as refused:
            loop.disturbance.set_config(context, bad)
        assert str(refused.value) == f"PlatformDisturbance.set_config: {message}"
        scenario = load_scenario("vertical_lift")
        scenario.disturbance = bad
        with pytest.raises(ValueError) as from_yaml:
            scenario.validate()
        assert str(from_yaml.value) == f"scenario vertical_lift: {message}"
    with pytest.raises(ValueError, match="disturbance must be a DisturbanceConfig"):
        loop.disturbance.set_config(context, {"force": [0.0, 0.0, 1.0]})
    np.testing.assert_array_equal(loop.disturbance.wrench_at(context, [0.0]), before)
    loop.disturbance.set_config(context, DisturbanceConfig(force=[1.0, 2.0, 3.0]))
    np.testing.assert_array_equal(loop.disturbance.wrench_at(context, [0.0])[0, 3:], [1, 2, 3])
