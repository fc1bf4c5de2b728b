import numpy as np
import pytest

from gsp_drake.controllers import (
    AdaptivePidController,
    AdaptivePidParameters,
    FiniteTimeSmcController,
    FiniteTimeSmcParameters,
    LinearSmcController,
    PdController,
    PdParameters,
    make_controller,
)


def _fixed(controller, r, r_dot, r_g, r_dot_g, r_ddot_g=None, dynamics=None):
    r_ddot_g = np.zeros(6) if r_ddot_g is None else r_ddot_g
    context = controller.CreateDefaultContext()
    for name, value in (("leg_lengths", r), ("leg_velocities", r_dot),
                        ("desired_leg_lengths", r_g), ("desired_leg_velocities", r_dot_g),
                        ("desired_leg_accelerations", r_ddot_g),
                        ("leg_space_dynamics", np.zeros(48) if dynamics is None else dynamics)):
        controller.GetInputPort(name).FixValue(context, value)
    return context, controller.GetOutputPort("leg_forces").Eval(context)


R_G = np.full(6, 1.2)
E1 = np.array([0.01, -0.02, 0.003, 0.0, -0.001, 0.004])
E2 = np.array([-0.1, 0.05, 0.0, 0.2, -0.03, 0.01])


def _dynamics(A, B_rdot, C):
    return np.concatenate([A.ravel(), B_rdot, C])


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
