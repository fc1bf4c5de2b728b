import numpy as np
import pytest

from gsp_drake.control import (
    AdaptivePidController,
    AdaptivePidParameters,
    FiniteTimeSmcController,
    FiniteTimeSmcParameters,
    LinearSmcController,
    PdController,
    PdParameters,
    make_controller,
)
from gsp_drake.model import LegSpaceTerms


def _fixed(controller, r, r_dot, r_g, r_dot_g, r_ddot_g=None, dynamics=None):
    r_ddot_g = np.zeros(6) if r_ddot_g is None else r_ddot_g
    context = controller.CreateDefaultContext()
    for port, value in ((controller.leg_lengths_input, r),
                        (controller.leg_velocities_input, r_dot),
                        (controller.desired_leg_lengths_input, r_g),
                        (controller.desired_leg_velocities_input, r_dot_g),
                        (controller.desired_leg_accelerations_input, r_ddot_g)):
        port.FixValue(context, value)
    if dynamics is not None:
        controller.leg_space_dynamics_input.FixValue(context, dynamics)
    return context, controller.leg_forces_output.Eval(context)


R_G = np.full(6, 1.2)
E1 = np.array([0.01, -0.02, 0.003, 0.0, -0.001, 0.004])
E2 = np.array([-0.1, 0.05, 0.0, 0.2, -0.03, 0.01])


def _dynamics(A, B_rdot, C):
    return LegSpaceTerms(A=A, B_rdot=B_rdot, C=C)


def test_pd_and_lsm_laws():
    _, f = _fixed(PdController(PdParameters(kp=500, kd=10)), R_G + E1, E2, R_G, np.zeros(6))
    np.testing.assert_allclose(f, -500 * E1 - 10 * E2)
    _, f = _fixed(LinearSmcController(), R_G + E1, E2, R_G, np.zeros(6))
    np.testing.assert_allclose(f, -8 * E2 - 30 * np.sign(E2 + 300 * E1))


def test_finite_time_smc_on_the_surface_is_the_model_feedforward():
    A = np.diag([1.0, 2.0, 1.5, 1.0, 0.8, 1.2]) + 0.1
    B_rdot = np.arange(6) * 0.1
    C = np.full(6, 4.2)
    r_ddot_g = np.array([0.5, -0.2, 0.1, 0.0, 0.3, -0.4])
    _, f = _fixed(FiniteTimeSmcController(), R_G, np.zeros(6), R_G, np.zeros(6), r_ddot_g,
                  _dynamics(A, B_rdot, C))
    # e1 = e2 = 0: s = 0, M = 0, sign(Λs) = 0, so f = -A G = B0ṙ + C0 + A0 r̈_g.
    np.testing.assert_allclose(f, B_rdot + C + A @ r_ddot_g, atol=1e-12)


def test_finite_time_smc_law_and_saturation():
    A, B_rdot, C = np.eye(6), np.zeros(6), np.zeros(6)
    p = FiniteTimeSmcParameters()
    ratio = p.m / p.n
    e1, e2 = E1, E2 + 1e-3
    s = (1 + e1 ** 2) ** ratio * np.arctan(e1) + p.h * np.sign(e2) * np.abs(e2) ** ratio
    M = (1 / (ratio * p.h)) * (1 + e1 ** 2) ** (ratio - 1) * (1 + 2 * ratio * e1 * np.arctan(e1)) \
        * np.sign(e2) * np.abs(e2) ** (2 - ratio)
    _, f = _fixed(FiniteTimeSmcController(), R_G + e1, e2, R_G, np.zeros(6),
                  dynamics=_dynamics(A, B_rdot, C))
    np.testing.assert_allclose(f, -M - p.d0 * np.sign(s) - p.k * s, rtol=1e-12)
    sat = FiniteTimeSmcController(FiniteTimeSmcParameters(switching="saturation", delta=1.0))
    _, f_sat = _fixed(sat, R_G + e1, e2, R_G, np.zeros(6), dynamics=_dynamics(A, B_rdot, C))
    lam_s = p.h * np.abs(e2) ** (ratio - 1) * s
    np.testing.assert_allclose(f_sat, -M - p.d0 * np.clip(lam_s, -1, 1) - p.k * s, rtol=1e-12)


def test_adaptive_pid_state_is_drake_state():
    controller = AdaptivePidController(AdaptivePidParameters(), period=1e-3)
    context, f0 = _fixed(controller, R_G + E1, E2, R_G, np.zeros(6))
    np.testing.assert_allclose(f0, -(500 * E1 + 20 * E2))
    state = context.get_discrete_state_vector().CopyToVector()
    updated = controller.EvalUniquePeriodicDiscreteUpdate(context).get_vector().CopyToVector()
    np.testing.assert_allclose(updated[:6], 1e-3 * E1)
    np.testing.assert_allclose(updated[6:12], 500 + 1e-3 * 1000 * E1 ** 2)
    np.testing.assert_allclose(updated[18:], 20 + 1e-3 * 500 * E1 * E2)
    np.testing.assert_array_equal(state, context.get_discrete_state_vector().CopyToVector())
    # A second step: K_i moves by h γ_i e1 ∫e1 now that the integral is not zero.
    context.SetDiscreteState(updated)
    second = controller.EvalUniquePeriodicDiscreteUpdate(context).get_vector().CopyToVector()
    np.testing.assert_allclose(second[:6], 2e-3 * E1)
    np.testing.assert_allclose(second[12:18], 1 + 1e-3 * 1000 * E1 * (1e-3 * E1))
    assert np.all((second[12:18] - 1.0)[E1 != 0] > 0)


def test_adaptive_pid_period_defaults_to_the_loop_time_step():
    controller = AdaptivePidController()
    assert controller.period is None
    controller.bind_time_step(2e-3)
    assert controller.period == 2e-3


def test_parameters_live_in_the_context():
    controller = PdController()
    context = controller.CreateDefaultContext()
    assert controller.get_parameters(context) == PdParameters(kp=500.0, kd=10.0)
    controller.set_parameters(context, kp=800.0)
    for port, value in ((controller.leg_lengths_input, R_G + E1),
                        (controller.leg_velocities_input, E2),
                        (controller.desired_leg_lengths_input, R_G),
                        (controller.desired_leg_velocities_input, np.zeros(6)),
                        (controller.desired_leg_accelerations_input, np.zeros(6))):
        port.FixValue(context, value)
    np.testing.assert_allclose(controller.leg_forces_output.Eval(context),
                               -800 * E1 - 10 * E2)
    with pytest.raises(ValueError, match="has no parameter 'ki'"):
        controller.set_parameters(context, ki=1.0)
    with pytest.raises(ValueError, match="kd must be finite and >= 0"):
        controller.set_parameters(context, kd=-1.0)
    smc = FiniteTimeSmcController()
    smc_context = smc.CreateDefaultContext()
    smc.set_parameters(smc_context, h=[0.1, 0.2, 0.3, 0.4, 0.5, 0.6], d0=24.0)
    got = smc.get_parameters(smc_context)
    assert got.h == [0.1, 0.2, 0.3, 0.4, 0.5, 0.6] and got.d0 == 24.0 and got.m == 5
    with pytest.raises(ValueError, match="odd"):
        smc.set_parameters(smc_context, m=4)


@pytest.mark.parametrize("kwargs, message", [
    (dict(m=4, n=3), "odd"),
    (dict(m=7, n=3), r"m/n must lie in \(1, 2\)"),
    (dict(m=3, n=3), r"m/n must lie in \(1, 2\)"),
    (dict(d0=-1.0), "d0 must be finite and >= 0"),
    (dict(k=np.nan), "k must be finite"),
    (dict(h=[0.4] * 5), "h must be one value or six"),
    (dict(h=0.0), "h must be finite and > 0"),
    (dict(switching="tanh"), "switching"),
])
def test_finite_time_parameters_are_checked(kwargs, message):
    with pytest.raises(ValueError, match=message):
        FiniteTimeSmcController(FiniteTimeSmcParameters(**kwargs))


def test_other_bad_parameters():
    with pytest.raises(ValueError, match="kp must be finite and >= 0"):
        PdController(PdParameters(kp=-5))
    with pytest.raises(ValueError, match="gamma_i"):
        AdaptivePidController(AdaptivePidParameters(gamma_i=-1))
    with pytest.raises(ValueError, match="unknown controller"):
        make_controller("mpc")
    with pytest.raises(ValueError, match="has no parameter 'kq'"):
        make_controller("pd", kq=3.0)
