"""Leg-force controllers (paper Sec. 3.2 and 4), each a LeafSystem with one port interface so
that any of them, or a user's own, swaps into the same Diagram.

Every controller has the input ports ``leg_lengths``, ``leg_velocities`` (measured r, ṙ),
``desired_leg_lengths``, ``desired_leg_velocities``, ``desired_leg_accelerations`` (r_g, ṙ_g,
r̈_g) and ``leg_space_dynamics`` (the nominal model, see ``LegSpaceDynamicsSystem``), and the
output port ``leg_forces`` (f, N, positive extends the leg). Model-free controllers never
evaluate ``leg_space_dynamics``, so the FK estimator and the model are not computed for them.
Errors: e1 = r - r_g, e2 = ṙ - ṙ_g.
"""

import dataclasses
import math

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from gsp_drake.dynamics import solve_small
from gsp_drake.systems import unpack_dynamics

INPUTS = ("leg_lengths", "leg_velocities", "desired_leg_lengths", "desired_leg_velocities",
          "desired_leg_accelerations")


class LegController(LeafSystem):
    """Base class: declares the shared ports; subclasses implement ``forces(context, e1, e2)``.

    .. pydrake_system::

        name: LegController
        input_ports:
        - leg_lengths
        - leg_velocities
        - desired_leg_lengths
        - desired_leg_velocities
        - desired_leg_accelerations
        - leg_space_dynamics
        output_ports:
        - leg_forces
    """

    uses_model = True  # False: the Diagram may leave out the FK estimator and the model

    def __init__(self):
        super().__init__()
        self._inputs = [self.DeclareVectorInputPort(name, 6) for name in INPUTS]
        self._dynamics = self.DeclareVectorInputPort("leg_space_dynamics", 48)
        self.DeclareVectorOutputPort("leg_forces", 6, self._calc_forces,
                                     prerequisites_of_calc=self._force_prerequisites())

    def _force_prerequisites(self):
        return {self.all_sources_ticket()}

    def errors(self, context):
        r, r_dot, r_g, r_dot_g = (port.Eval(context) for port in self._inputs[:4])
        return r - r_g, r_dot - r_dot_g

    def dynamics(self, context):
        return unpack_dynamics(self._dynamics.Eval(context))

    def _calc_forces(self, context, output):
        e1, e2 = self.errors(context)
        f = self.forces(context, e1, e2)
        if not math.isfinite(f.sum()):
            raise RuntimeError(f"{type(self).__name__}: the controller's leg_forces are not "
                               f"finite at t = {context.get_time():.4f} s: {f}")
        output.SetFromVector(f)

    def forces(self, context, e1, e2):
        raise NotImplementedError


def _check_nonnegative(**gains):
    for name, value in gains.items():
        value = np.asarray(value, dtype=float)
        if not np.all(np.isfinite(value)) or np.any(value < 0):
            raise ValueError(f"{name} must be finite and >= 0, got {value}")


def _check_positive(**gains):
    for name, value in gains.items():
        value = np.asarray(value, dtype=float)
        if not np.all(np.isfinite(value)) or np.any(value <= 0):
            raise ValueError(f"{name} must be finite and > 0, got {value}")


@dataclasses.dataclass
class PdParameters:
    kp: float = 500.0
    kd: float = 10.0


class PdController(LegController):
    """f = -K_p e1 - K_d e2 (no gravity compensation, as in the paper)."""

    uses_model = False

    def __init__(self, parameters=None):
        self.parameters = parameters or PdParameters()
        _check_nonnegative(kp=self.parameters.kp, kd=self.parameters.kd)
        super().__init__()

    def forces(self, context, e1, e2):
        return -self.parameters.kp * e1 - self.parameters.kd * e2


@dataclasses.dataclass
class LinearSmcParameters:
    k1: float = 300.0
    k2: float = 8.0
    k3: float = 30.0


class LinearSmcController(LegController):
    """Linear sliding mode: s = e2 + k1 e1, f = -k2 e2 - k3 sign(s)."""

    uses_model = False

    def __init__(self, parameters=None):
        self.parameters = parameters or LinearSmcParameters()
        p = self.parameters
        _check_nonnegative(k1=p.k1, k2=p.k2, k3=p.k3)
        super().__init__()

    def forces(self, context, e1, e2):
        p = self.parameters
        return -p.k2 * e2 - p.k3 * np.sign(e2 + p.k1 * e1)


@dataclasses.dataclass
class AdaptivePidParameters:
    kp: float = 500.0
    ki: float = 1.0
    kd: float = 20.0
    gamma_p: float = 1000.0
    gamma_i: float = 1000.0
    gamma_d: float = 500.0


class AdaptivePidController(LegController):
    """PID on e1 with gains adapted by the gradient (MIT) rule, per leg:

        K̇_p = γ_p e1²,  K̇_i = γ_i e1 ∫e1,  K̇_d = γ_d e1 e2,  f = -(K_p e1 + K_i ∫e1 + K_d e2).

    The integral and the gains are discrete state (24 = 4 x 6), updated every ``period`` by
    forward Euler.
    """

    uses_model = False

    def __init__(self, parameters=None, period=1e-3):
        self.parameters = parameters or AdaptivePidParameters()
        p = self.parameters
        _check_nonnegative(kp=p.kp, ki=p.ki, kd=p.kd, gamma_p=p.gamma_p, gamma_i=p.gamma_i,
                           gamma_d=p.gamma_d)
        _check_positive(period=period)
        super().__init__()
        self.period = float(period)
        initial = np.concatenate([np.zeros(6), np.full(6, p.kp), np.full(6, p.ki),
                                  np.full(6, p.kd)])
        self._state = self.DeclareDiscreteState(BasicVector(initial))
        self.DeclarePeriodicDiscreteUpdateEvent(self.period, 0.0, self._update)

    def _force_prerequisites(self):
        return {self.all_input_ports_ticket(), self.xd_ticket()}

    def forces(self, context, e1, e2):
        x = context.get_discrete_state(self._state).get_value()
        integral, kp, ki, kd = x[:6], x[6:12], x[12:18], x[18:]
        return -(kp * e1 + ki * integral + kd * e2)

    def _update(self, context, discrete_state):
        e1, e2 = self.errors(context)
        p, h = self.parameters, self.period
        x = context.get_discrete_state(self._state).get_value()
        integral = x[:6]
        new = x.copy()
        new[:6] = integral + h * e1
        new[6:12] += h * p.gamma_p * e1 * e1
        new[12:18] += h * p.gamma_i * e1 * integral
        new[18:] += h * p.gamma_d * e1 * e2
        discrete_state.get_mutable_vector(self._state).SetFromVector(new)


def signed_power(x, p):
    """sign(x) |x|^p, the fractional power that keeps the sign."""
    return np.sign(x) * np.abs(x) ** p


@dataclasses.dataclass
class FiniteTimeSmcParameters:
    """The proposed controller's parameters (Case 1, reused in Cases 2-3). ``m``, ``n``:
    positive odd integers with 1 < m/n < 2; ``h``: surface gains (one value or six)."""

    d0: float = 48.0
    k: float = 100.0
    m: int = 5
    n: int = 3
    h: float | list[float] = 0.4
    switching: str = "sign"
    delta: float = 1e-6


def validate_finite_time(p):
    for name in ("m", "n"):
        value = getattr(p, name)
        if not float(value).is_integer() or value <= 0 or int(value) % 2 == 0:
            raise ValueError(f"{name} must be a positive odd integer, got {value}")
    if not 1 < p.m / p.n < 2:
        raise ValueError(f"m/n must lie in (1, 2), got {p.m}/{p.n} = {p.m / p.n:.4g}")
    _check_nonnegative(d0=p.d0, k=p.k)
    _check_positive(h=p.h)
    h = np.broadcast_to(np.asarray(p.h, dtype=float), (6,)) if np.ndim(p.h) == 0 else \
        np.asarray(p.h, dtype=float)
    if h.shape != (6,):
        raise ValueError(f"h must be one value or six, got {p.h}")
    if p.switching not in ("sign", "saturation"):
        raise ValueError(f"switching must be 'sign' or 'saturation', got {p.switching!r}")
    if p.switching == "saturation":
        _check_positive(delta=p.delta)
    return h


class FiniteTimeSmcController(LegController):
    """The paper's finite-time sliding-mode controller (Sec. 3.2; §6 of the equations note):

        α = (1 + e1²)^{m/n} arctan e1,   s = α + h e2^{m/n}
        M = n/(m h) (1 + e1²)^{m/n - 1} (1 + (2m/n) e1 arctan e1) e2^{2 - m/n}
        G = -A0⁻¹ (B0 ṙ + C0) - r̈_g
        f = -A0 (M + G) - A0 (d0 sign(Λ s) + k s),   Λ = h e2^{m/n - 1}

    (powers keep the sign of their base). ``switching="saturation"`` replaces sign(x) with
    clip(x / δ, -1, 1).
    """

    def __init__(self, parameters=None):
        self.parameters = parameters or FiniteTimeSmcParameters()
        self._h = validate_finite_time(self.parameters)
        super().__init__()
        p = self.parameters
        self._ratio = p.m / p.n

    def forces(self, context, e1, e2):
        p, h, ratio = self.parameters, self._h, self._ratio
        A0, B0_rdot, C0 = self.dynamics(context)
        r_ddot_g = self._inputs[4].Eval(context)
        atan = np.arctan(e1)
        one_plus = 1.0 + e1 * e1
        s = one_plus ** ratio * atan + h * signed_power(e2, ratio)
        M = (1.0 / (ratio * h)) * one_plus ** (ratio - 1.0) * (1.0 + 2.0 * ratio * e1 * atan) \
            * signed_power(e2, 2.0 - ratio)
        G = -solve_small(A0, B0_rdot + C0) - r_ddot_g
        lam_s = h * np.abs(e2) ** (ratio - 1.0) * s
        if p.switching == "sign":
            switch = np.sign(lam_s)
        else:
            switch = np.clip(lam_s / p.delta, -1.0, 1.0)
        return -A0 @ (M + G) - A0 @ (p.d0 * switch + p.k * s)


CONTROLLERS = {
    "pd": lambda: PdController(),
    "adaptive_pid": lambda: AdaptivePidController(),
    "linear_smc": lambda: LinearSmcController(),
    "finite_time_smc": lambda: FiniteTimeSmcController(),
    "finite_time_smc_sat": lambda: FiniteTimeSmcController(
        FiniteTimeSmcParameters(switching="saturation")),
}
MODEL_BASED = {"finite_time_smc", "finite_time_smc_sat"}


def make_controller(name):
    if name not in CONTROLLERS:
        raise ValueError(f"unknown controller {name!r}: choose one of {sorted(CONTROLLERS)}")
    return CONTROLLERS[name]()
