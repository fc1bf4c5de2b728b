import xml.etree.ElementTree as ET

import numpy as np
import pytest

from gsp_drake.kinematics import inverse_kinematics
from gsp_drake.model import default_sdf_path, make_plant, make_sdf

from .conftest import load_script

model_checks = load_script("model_checks")
equilibrium_drift = model_checks.equilibrium_drift
simulate_driven_motion = model_checks.simulate_driven_motion

DRAKE_NS = "{http://drake.mit.edu}"


@pytest.fixture(scope="module")
def built(geometry):
    builder, gsp = make_plant(geometry)
    diagram = builder.Build()
    return diagram, gsp


def _plant_context(diagram, gsp):
    context = diagram.CreateDefaultContext()
    return context, gsp.plant.GetMyMutableContextFromRoot(context)


def test_sdf_in_models_is_generated_from_the_geometry(geometry):
    assert default_sdf_path().read_text() == make_sdf(geometry), (
        "models/gough_stewart.sdf is stale: run `gsp-drake generate-model`")


def test_sdf_constraints_and_joints_are_the_geometry(geometry):
    root = ET.parse(default_sdf_path()).getroot()
    model = root.find("model")
    balls = model.findall(f"{DRAKE_NS}ball_constraint")
    assert len(balls) == 6
    for i, ball in enumerate(balls):
        assert ball.find(f"{DRAKE_NS}ball_constraint_body_A").text == f"upper_{i + 1}"
        assert ball.find(f"{DRAKE_NS}ball_constraint_body_B").text == "platform"
        p_BQ = np.array(ball.find(f"{DRAKE_NS}ball_constraint_p_BQ").text.split(), float)
        np.testing.assert_array_equal(p_BQ, geometry.platform_points[i])
    types = {j.get("name"): j.get("type") for j in model.findall("joint")}
    assert sum(t == "universal" for t in types.values()) == 6
    assert sum(t == "prismatic" for t in types.values()) == 6


def test_plant_joint_positions_are_the_geometry(built, geometry):
    diagram, gsp = built
    _, pc = _plant_context(diagram, gsp)
    for i in range(6):
        p_WAi = gsp.plant.EvalBodyPoseInWorld(pc, gsp.lower[i]).translation()
        np.testing.assert_allclose(p_WAi, geometry.base_points[i], atol=1e-12)
    p, _ = gsp.platform_pose(pc)
    np.testing.assert_allclose(p, geometry.home_position, atol=1e-12)
    assert gsp.loop_closure_gaps(pc).max() < 1e-9


def test_six_degrees_of_freedom_once_closed(built, poses):
    diagram, gsp = built
    _, pc = _plant_context(diagram, gsp)
    p, q = poses
    gsp.assemble(pc, p[3], q[3])
    Jc = gsp.constraint_jacobian(pc)
    assert Jc.shape == (18, 24)
    singular_values = np.linalg.svd(Jc, compute_uv=False)
    assert singular_values[-1] > 1e-3  # the 18 constraints are independent
    assert gsp.plant.num_velocities() - np.linalg.matrix_rank(Jc) == 6
    S = gsp.leg_velocity_basis(pc)
    np.testing.assert_allclose(Jc @ S, 0.0, atol=1e-12)


def test_assembly_closes_the_chain_and_lengths_match_ik(built, geometry, poses):
    diagram, gsp = built
    _, pc = _plant_context(diagram, gsp)
    p, q = poses
    for k in range(0, 200, 20):
        gsp.assemble(pc, p[k], q[k])
        assert gsp.loop_closure_gaps(pc).max() < 1e-9
        pose_p, pose_q = gsp.platform_pose(pc)
        np.testing.assert_allclose(pose_p, p[k], atol=1e-12)
        ik = inverse_kinematics(geometry, p[k], q[k])
        np.testing.assert_allclose(gsp.leg_lengths(pc), ik, atol=1e-12)
        # The same lengths measured between the bodies' joint centres, not from q.
        on_legs, _ = gsp.ball_points(pc)
        p_WA = np.array([gsp.plant.EvalBodyPoseInWorld(pc, b).translation() for b in gsp.lower])
        np.testing.assert_allclose(np.linalg.norm(on_legs - p_WA, axis=1), ik, atol=1e-12)


def test_assembly_refuses_a_pose_outside_the_stroke(built, geometry):
    diagram, gsp = built
    _, pc = _plant_context(diagram, gsp)
    with pytest.raises(ValueError, match="outside the stroke"):
        gsp.assemble(pc, geometry.home_position + [0, 0, 0.5], [1, 0, 0, 0])


def test_static_equilibrium_forces_hold_the_platform(built, poses):
    diagram, gsp = built
    p, q = poses
    _, pc = _plant_context(diagram, gsp)
    gsp.assemble(pc, p[5], q[5])
    f = gsp.static_equilibrium_forces(pc)
    assert np.all(np.isfinite(f)) and np.all(f > 0)
    drift, gap = equilibrium_drift(diagram, gsp, p[5], q[5], duration=1.0)
    assert drift < 1e-4 and gap < 1e-6
    # With 10 % less the platform sinks: the check can fail.
    drift, _ = equilibrium_drift(diagram, gsp, p[5], q[5], duration=0.2, scale=0.9)
    assert drift > 1e-3


def test_loop_stays_closed_under_leg_forces(built):
    """2 s of a 0.8 Hz motion of a few cm and degrees, driven by leg forces."""
    diagram, gsp = built
    motion = simulate_driven_motion(diagram, gsp, duration=2.0)
    assert motion.max_displacement_m > 0.05  # it did move (6 cm at the peak)
    assert motion.final_leg_error_m < 2e-3
    assert motion.max_loop_gap_m < 1e-6


def test_custom_platform_builds_and_closes(other_geometry):
    builder, gsp = make_plant(other_geometry)
    diagram = builder.Build()
    context, pc = _plant_context(diagram, gsp)
    assert gsp.loop_closure_gaps(pc).max() < 1e-9
    np.testing.assert_allclose(gsp.plant.CalcTotalMass(pc) - 1.0,  # the base link is 1 kg
                               other_geometry.platform_mass + 12 * 0.1, atol=1e-12)
    p = other_geometry.home_position + [0.02, -0.01, 0.03]
    gsp.assemble(pc, p, [1, 0, 0, 0])
    np.testing.assert_allclose(gsp.leg_lengths(pc),
                               inverse_kinematics(other_geometry, p, [1, 0, 0, 0]), atol=1e-12)
    assert gsp.loop_closure_gaps(pc).max() < 1e-9


def test_compiled_gaps_are_the_plants_body_poses_gaps(built):
    # The watchdog's kernel (the loop's path) against the gaps from the plant's own body
    # poses, at states off the closed loop (random joint positions: gaps of centimetres).
    from gsp_drake.model.plant import worst_gap

    diagram, gsp = built
    _, pc = _plant_context(diagram, gsp)
    rng = np.random.default_rng(5)
    q0 = gsp.plant.GetPositions(pc).copy()
    for _ in range(20):
        q = q0 + rng.normal(scale=0.02, size=q0.shape)
        q[gsp.platform_position_indices[:4]] /= np.linalg.norm(q[gsp.platform_position_indices[:4]])
        gsp.plant.SetPositions(pc, q)
        expected = gsp.loop_closure_gaps(pc)
        assert expected.max() > 1e-3
        np.testing.assert_allclose(gsp.loop_closure_gaps_from_positions(q), expected,
                                   rtol=1e-12, atol=1e-15)
        assert worst_gap(expected) == expected.max()
    assert np.isnan(worst_gap(np.array([0.0, np.nan, 1.0, 0.0, 0.0, 0.0])))
    gsp.plant.SetPositions(pc, q0)
