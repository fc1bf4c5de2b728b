import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from gsp_drake.kinematics import ForwardKinematics, inverse_kinematics, rpy_quaternion
from gsp_drake.model import make_plant
from gsp_drake.model.dynamics import LegSpaceDynamics


@pytest.fixture(scope="module")
def model(geometry):
    return LegSpaceDynamics(geometry)


POSE = ([0.03, -0.02, 0.04], (0.05, -0.04, 0.1))
R_DOT = np.array([0.1, -0.2, 0.05, 0.3, -0.1, 0.2])


def _pose(geometry):
    return geometry.home_position + POSE[0], rpy_quaternion(*POSE[1])


def test_written_out_jacobian_is_the_plants(model, geometry):
    p, q = _pose(geometry)
    model.gsp.assemble(model.context, p, q)
    np.testing.assert_allclose(model.constraint_jacobian(p, q),
                               model.gsp.constraint_jacobian(model.context), atol=1e-13)


def test_inertia_is_symmetric_positive_definite(model, geometry):
    p, q = _pose(geometry)
    terms = model.evaluate(p, q, R_DOT)
    np.testing.assert_allclose(terms.A, terms.A.T, atol=1e-12)
    assert np.linalg.eigvalsh(terms.A).min() > 0.1


def test_gravity_term_is_the_static_equilibrium(model, geometry):
    p, q = _pose(geometry)
    terms = model.evaluate(p, q, np.zeros(6))
    model.gsp.assemble(model.context, p, q)
    np.testing.assert_allclose(terms.C, model.gsp.static_equilibrium_forces(model.context),
                               atol=1e-12)
    np.testing.assert_allclose(terms.B_rdot, 0.0, atol=1e-14)  # quadratic in ṙ
    # Total weight carried: platform + half of each leg, roughly; C is not a trivial zero.
    assert 2.0 < terms.C.mean() < 6.0


def test_model_predicts_the_plants_leg_motion(model, geometry):
    """r̈ = A⁻¹ (f - Bṙ - C), integrated for 20 ms (RK4, pose by FK), against the simulated
    plant (0.1 ms steps, same parameters) from a moving state under known leg forces. (One
    step is no test: SAP enforces the loop at the velocity level, so J̇_c v shows up over the
    following steps, not in the first.)"""
    p, q = _pose(geometry)
    f = model.evaluate(p, q, np.zeros(6)).C + np.array([3.0, -2.0, 1.0, 4.0, -1.0, 0.5])
    duration, h = 0.02, 1e-4
    builder, gsp = make_plant(geometry, time_step=h)
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    pc = gsp.plant.GetMyMutableContextFromRoot(context)
    gsp.assemble(pc, p, q)
    gsp.plant.SetVelocities(pc, gsp.leg_velocity_basis(pc) @ R_DOT)
    gsp.plant.get_actuation_input_port().FixValue(pc, f)
    Simulator(diagram, context).AdvanceTo(duration)

    fk = ForwardKinematics(geometry, "svr")

    def derivative(x):
        pose = fk.solve(x[:6])
        terms = model.evaluate(pose.position, pose.quaternion, x[6:])
        return np.concatenate([x[6:], np.linalg.solve(terms.A, f - terms.B_rdot - terms.C)])

    x = np.concatenate([inverse_kinematics(geometry, p, q), R_DOT])
    for _ in range(int(round(duration / h))):
        k1 = derivative(x)
        k2 = derivative(x + 0.5 * h * k1)
        k3 = derivative(x + 0.5 * h * k2)
        k4 = derivative(x + h * k3)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    assert np.abs(gsp.leg_velocities(pc) - R_DOT).max() > 0.05  # the legs did accelerate
    np.testing.assert_allclose(gsp.leg_velocities(pc), x[6:], atol=1e-4)
    np.testing.assert_allclose(gsp.leg_lengths(pc), x[:6], atol=1e-5)
    # The velocity-dependent term matters: without it the prediction misses.
    assert np.abs(model.evaluate(p, q, R_DOT).B_rdot).max() > 0.05


def test_compiled_model_equals_the_control_plant_at_1000_states(geometry):
    """The loop's closed-form leg-space model against Drake's control plant (the reference):
    A0, B0 ṙ and C0 at 1000 random workspace poses and leg velocities."""
    from gsp_drake.kinematics import Workspace, sample_poses
    from gsp_drake.model.dynamics import CompiledLegSpaceModel, LegSpaceDynamics

    reference, compiled = LegSpaceDynamics(geometry), CompiledLegSpaceModel(geometry)
    rng = np.random.default_rng(7)
    p, q = sample_poses(geometry, Workspace(), 1000, rng)
    worst = np.zeros(3)
    for k in range(1000):
        r_dot = rng.normal(size=6) * 0.3
        a, b = reference.evaluate(p[k], q[k], r_dot), compiled.evaluate(p[k], q[k], r_dot)
        for j, (x, y) in enumerate(((a.A, b.A), (a.B_rdot, b.B_rdot), (a.C, b.C))):
            worst[j] = max(worst[j], np.abs(x - y).max() / np.abs(x).max())
    assert np.all(worst < 1e-10), worst


def test_compiled_model_needs_slender_legs(geometry):
    import dataclasses

    from gsp_drake.model.dynamics import (
        CompiledLegSpaceModel,
        LegSpaceDynamics,
        make_leg_space_model,
    )

    thick = dataclasses.replace(geometry, leg_section_inertia=[0.006, 0.006, 0.001])
    with pytest.raises(ValueError, match="slender leg sections"):
        CompiledLegSpaceModel(thick)
    assert isinstance(make_leg_space_model(thick), LegSpaceDynamics)
    assert isinstance(make_leg_space_model(geometry), CompiledLegSpaceModel)
