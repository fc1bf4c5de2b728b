"""Adaptive PID (the paper's APID comparison, Sec. 4; the paper gives no adaptation law, this is
the gradient (MIT) rule)."""

import dataclasses
from typing import cast

import numpy as np
from pydrake.systems.framework import Context, DiscreteValues

from gsp_drake.control.base import (
    ControllerParameters,
    PeriodicLegController,
    check_nonnegative,
)


@dataclasses.dataclass
class AdaptivePidParameters(ControllerParameters):
    """Initial gains and adaptation rates of the adaptive PID (every value >= 0).

    Attributes:
        kp: initial proportional gain (N/m).
        ki: initial integral gain (N/(m s)).
        kd: initial derivative gain (N s/m).
        gamma_p: adaptation rate γ_p of K_p.
        gamma_i: adaptation rate γ_i of K_i.
        gamma_d: adaptation rate γ_d of K_d.
    """

    kp: float = 500.0
    ki: float = 1.0
    kd: float = 20.0
    gamma_p: float = 1000.0
    gamma_i: float = 1000.0
    gamma_d: float = 500.0

    def validate(self) -> None:
        check_nonnegative(**dataclasses.asdict(self))


class AdaptivePidController(PeriodicLegController):
    """PID on e1 with gains adapted by the gradient (MIT) rule, per leg:

        K̇_p = γ_p e1²,  K̇_i = γ_i e1 ∫e1,  K̇_d = γ_d e1 e2,  f = -(K_p e1 + K_i ∫e1 + K_d e2).

    The integral and the gains are discrete state (24 = 4 x 6: ∫e1, K_p, K_i, K_d), set from
    the Context's initial gains at initialization and updated every ``period`` s by forward
    Euler; ``period=None`` takes the closed loop's time step. (In the closed loop the discrete
    plant advances its state in an unrestricted update, which Drake runs before the discrete
    updates of the same time, so the update at t_n integrates the legs of t_(n+1) against the
    desired sample of t_n: ``errors``, not the sliding modes' advanced ``next_errors``.)

    Args:
        parameters: the initial gains and rates; default ``AdaptivePidParameters()``.
        period: the update period (s); None: the closed loop's time step.
    """

    uses_model = False

    def __init__(self, parameters: AdaptivePidParameters | None = None,
                 period: float | None = None) -> None:
        p = parameters or AdaptivePidParameters()
        super().__init__(p)
        self._declare_periodic_state(self._initial_state(np.array([p.kp, p.ki, p.kd])), period)

    @staticmethod
    def _initial_state(gains: np.ndarray) -> np.ndarray:
        return np.concatenate([np.zeros(6), np.repeat(gains, 6)])

    def _initialize(self, context: Context, discrete_state: DiscreteValues) -> None:
        p, slot = self.parameter_vector(context), self.slots
        gains = np.array([p[slot["kp"]], p[slot["ki"]], p[slot["kd"]]])
        discrete_state.get_mutable_vector(self._state).SetFromVector(self._initial_state(gains))

    def forces(self, context: Context, e1: np.ndarray, e2: np.ndarray) -> np.ndarray:
        x = context.get_discrete_state(self._state).get_value()
        integral, kp, ki, kd = x[:6], x[6:12], x[12:18], x[18:]
        return -(kp * e1 + ki * integral + kd * e2)

    def _update(self, context: Context, discrete_state: DiscreteValues) -> None:
        e1, e2 = self.errors(context)
        p, slot = self.parameter_vector(context), self.slots
        gamma_p, gamma_i, gamma_d = p[slot["gamma_p"]], p[slot["gamma_i"]], p[slot["gamma_d"]]
        h = cast(float, self.period)  # declared before the first update
        x = context.get_discrete_state(self._state).get_value()
        integral = x[:6]
        new = x.copy()
        new[:6] = integral + h * e1
        new[6:12] += h * gamma_p * e1 * e1
        new[12:18] += h * gamma_i * e1 * integral
        new[18:] += h * gamma_d * e1 * e2
        discrete_state.get_mutable_vector(self._state).SetFromVector(new)
