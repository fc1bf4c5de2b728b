"""The super-twisting algorithm (a second-order sliding mode the paper does not compare
against) on the leg-space model's equivalent control.

Sources: A. Levant, "Sliding order and sliding accuracy in sliding mode control", International
Journal of Control 58(6), 1247-1263, 1993 (the algorithm, its finite-time convergence, and
the accuracy |s| = O(h²) under sampling with period h); J. A. Moreno, M. Osorio, "Strict
Lyapunov functions for the super-twisting algorithm", IEEE TAC 57(4), 1035-1040, 2012 (the
quadratic Lyapunov function and its gain conditions); R. Seeber, M. Horn, "Stability proof
for a well-established super-twisting parameter setting", Automatica 84, 241-243, 2017 (for
Levant's k1 = 1.5 √L, k2 = 1.1 L, which Moreno and Osorio's sufficient conditions do not
cover).
"""

import dataclasses
import math
from typing import cast

import numpy as np
from numba import njit
from pydrake.systems.framework import Context, DiscreteValues

from gsp_drake.control.base import (
    ControllerParameters,
    PeriodicLegController,
    check_positive,
)

LAW_PARAMETERS = ("c", "L", "k1_factor", "k2_factor")
I_C, I_L, I_K1, I_K2 = range(len(LAW_PARAMETERS))


@dataclasses.dataclass
class SuperTwistingParameters(ControllerParameters):
    """s = e2 + c e1 per leg; k1 = ``k1_factor`` √L, k2 = ``k2_factor`` L (Levant's 1.5, 1.1).

    ``L`` (m/s³) bounds the rate of the perturbation ρ that the model's equivalent control
    leaves in ṡ (divided by the input gain Γ, see the controller). The default is this
    platform's. With the plant 1.2 × the model, ρ = -(1/6)(r̈_g - c e2 + A0⁻¹(B0ṙ + C0)) +
    A⁻¹τ_d; in Case 2 the integral w (which settles at -ρ/Γ) measures it at ≈ 2.4 m/s² on every
    leg, changing by ≲ 10 m/s³: any L ≥ 10 covers Case 2. The Case 3 step is a jump that no
    Lipschitz bound covers: w must travel 46-55 m/s² (measured: 52.8 on legs 1, 3, 5). L = 1000
    gives k2 = 1100 m/s³, which travels 55 m/s² in 50 ms, five surface time constants 1/c.

    ``c`` (1/s): on the surface e1 decays as exp(-c t); c = 100 is 10× below the sampling rate
    and ~16× above the trajectory's highest frequency (1 Hz = 6.3 rad/s).

    Attributes:
        c: surface slope (1/s): s = e2 + c e1.
        L: the perturbation's rate bound (m/s³).
        k1_factor: k1 = k1_factor √L (Levant's 1.5).
        k2_factor: k2 = k2_factor L (Levant's 1.1), > 1.
    """

    c: float = 100.0
    L: float = 1000.0
    k1_factor: float = 1.5
    k2_factor: float = 1.1

    def validate(self) -> None:
        check_positive(c=self.c, L=self.L, k1_factor=self.k1_factor, k2_factor=self.k2_factor)
        if self.k2_factor <= 1.0:
            raise ValueError(f"k2_factor must be > 1 (k2 = k2_factor L must exceed the "
                             f"perturbation's rate bound L, or w cannot follow it), got "
                             f"{self.k2_factor}")

    @property
    def k1(self) -> float:
        """k1 = ``k1_factor`` √L (m^½/s)."""
        return self.k1_factor * math.sqrt(self.L)

    @property
    def k2(self) -> float:
        """k2 = ``k2_factor`` L (m/s³)."""
        return self.k2_factor * self.L

    def lyapunov_certified(self) -> bool:
        """Whether Moreno and Osorio's quadratic Lyapunov function certifies these gains for a
        perturbation rate |ρ̇| ≤ L (their condition with no state-dependent term,
        k2 > 3L + 2L²/k1², i.e. k2_factor > 3 + 2 / k1_factor²). Levant's 1.5, 1.1 are not
        certified by it; they are by Seeber and Horn (2017).

        Returns:
            True if k2_factor > 3 + 2 / k1_factor².
        """
        return self.k2_factor > 3.0 + 2.0 / self.k1_factor ** 2


@njit(cache=True)
def _sign(x: float) -> float:
    return 1.0 if x > 0 else (-1.0 if x < 0 else 0.0)


@njit(cache=True)
def super_twisting_forces(e1: np.ndarray, e2: np.ndarray, A0: np.ndarray, bias: np.ndarray,
                          r_ddot_g: np.ndarray, w: np.ndarray, parameters: np.ndarray,
                          index: np.ndarray) -> np.ndarray:
    """f = A0 (r̈_g - c e2 - k1 |s|^½ sign s + w) + B0ṙ + C0 (``bias`` = B0ṙ + C0), compiled;
    ``index`` the places of ``LAW_PARAMETERS`` in ``parameters``."""
    c = parameters[index[I_C]]
    k1 = parameters[index[I_K1]] * math.sqrt(parameters[index[I_L]])
    u = np.empty(6)
    for i in range(6):
        s = e2[i] + c * e1[i]
        u[i] = r_ddot_g[i] - c * e2[i] - k1 * math.sqrt(abs(s)) * _sign(s) + w[i]
    return A0 @ u + bias


@njit(cache=True)
def super_twisting_update(e1: np.ndarray, e2: np.ndarray, w: np.ndarray, parameters: np.ndarray,
                          index: np.ndarray, period: float) -> np.ndarray:
    """w after one period: forward Euler of ẇ = -k2 sign(s)."""
    c = parameters[index[I_C]]
    k2 = parameters[index[I_K2]] * parameters[index[I_L]]
    new = np.empty(6)
    for i in range(6):
        new[i] = w[i] - period * k2 * _sign(e2[i] + c * e1[i])
    return new


class SuperTwistingController(PeriodicLegController):
    """The super-twisting algorithm per leg, on the nominal model's equivalent control:

        s = e2 + c e1,   f = A0 (r̈_g - c e2 + v) + B0ṙ + C0,
        v = -k1 |s|^½ sign(s) + w,   ẇ = -k2 sign(s).

    With the plant's A = Γ⁻¹A0 (here Γ = 1/1.2: the plant is heavier), ṡ = Γ v + ρ; the
    algorithm drives s and ṡ to zero in finite time if |ρ̇| ≤ Γ L and the gains are large
    enough (Levant 1993), and, sampled every h, keeps |s| = O(h²): the control is continuous
    (the switching is in ẇ), so it does not chatter like a sign(s) law. The integral w (six)
    is Drake discrete state: zero at initialization (every run starts from it), updated every
    ``period`` s by forward Euler; ``period=None`` takes the closed loop's time step.

    Args:
        parameters: the gains; default ``SuperTwistingParameters()``.
        period: the update period of w (s); None: the closed loop's time step.

    .. pydrake_system::

        name: SuperTwistingController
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

    parameters_type = SuperTwistingParameters
    label = "STA"
    color = "tab:brown"

    def __init__(self, parameters: SuperTwistingParameters | None = None,
                 period: float | None = None) -> None:
        p = parameters or SuperTwistingParameters()
        super().__init__(p)
        self._index = type(p).slot_index(*LAW_PARAMETERS)
        self._declare_periodic_state(np.zeros(6), period)

    def integral(self, context: Context) -> np.ndarray:
        """The integral term w held in the controller's ``context``.

        Args:
            context: the controller's own Context.

        Returns:
            w (m/s², six).
        """
        return context.get_discrete_state(self._state).get_value()

    def _initialize(self, context: Context, discrete_state: DiscreteValues) -> None:
        discrete_state.get_mutable_vector(self._state).SetFromVector(np.zeros(6))

    def forces(self, context: Context, e1: np.ndarray, e2: np.ndarray) -> np.ndarray:
        model = self.dynamics(context)
        return super_twisting_forces(e1, e2, model.A, model.B_rdot + model.C,
                                     self.desired_leg_accelerations_input.Eval(context),
                                     self.integral(context), self.parameter_vector(context),
                                     self._index)

    def _update(self, context: Context, discrete_state: DiscreteValues) -> None:
        period = cast(float, self.period)  # declared before the first update
        e1, e2 = self.next_errors(context, period)
        discrete_state.get_mutable_vector(self._state).SetFromVector(super_twisting_update(
            e1, e2, self.integral(context), self.parameter_vector(context), self._index,
            period))
