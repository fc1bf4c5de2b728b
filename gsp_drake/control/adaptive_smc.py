"""Adaptive-gain sliding mode (a controller the paper does not compare against): a
super-twisting law whose gains rise only while |s| is outside a band and fall back inside it,
so that they stay near what the perturbation needs instead of a fixed worst-case bound: low
gains (little chattering, little effort) while tracking, high ones under a disturbance step.

Source: Y. Shtessel, M. Taleb, F. Plestan, "A novel adaptive-gain supertwisting sliding mode
controller: methodology and application", Automatica 48(5), 759-769, 2012 (the gain α rises
at a constant rate while |σ| > μ and falls at it inside, down to a floor α_m; β = 2εα), built
on the band idea of F. Plestan, Y. Shtessel, V. Brégeault, A. Poznyak, "New methodologies for
adaptive sliding mode control", International Journal of Control 83(9), 1907-1919, 2010. The
super-twisting algorithm itself: A. Levant, International Journal of Control 58(6), 1993.
"""

import dataclasses
import math
from typing import cast

import numpy as np
from numba import njit
from numpy.typing import ArrayLike
from pydrake.systems.framework import Context, DiscreteValues

from gsp_drake.control.base import (
    ControllerParameters,
    PeriodicLegController,
    check_positive,
)

LAW_PARAMETERS = ("c", "rate", "epsilon", "band", "gain_floor", "gain_ceiling")
I_C, I_RATE, I_EPSILON, I_BAND, I_FLOOR, I_CEILING = range(len(LAW_PARAMETERS))


@dataclasses.dataclass
class AdaptiveSmcParameters(ControllerParameters):
    """s = e2 + c e1 per leg; the gains α (per leg, from ``initial_gain``) and β = 2 ``epsilon``
    α adapt as α̇ = ``rate`` sign(|s| - ``band``), α held in [``gain_floor``,
    ``gain_ceiling``]. α is Levant's k1, β his k2 (units: α m^½ s^-3/2, β m/s³).

    Defaults, from this platform's perturbation and the super-twisting controller's reasoning
    (``SuperTwistingParameters``): Case 2's perturbation changes at ≲ 10 m/s³, whose Levant
    gain 1.5 √10 = 4.7 is the floor (and the start); the Case 3 step needs the gains of
    L = 1000 m/s³ (α = 1.5 √L = 47, β = 1.1 L = 1100), so ``epsilon`` = 11.6 puts β/α = 2ε on
    Levant's ratio there, and ``rate`` = 1000 /s takes α from the floor to 47 in ~45 ms, five
    surface time constants 1/c. ``band`` = 0.01 m/s: |s| ≤ band holds e1 to band/c = 0.1 mm
    on the surface. ``gain_ceiling`` = 350: Levant's α for the step seen within one 1 ms sample
    (55 m/s² / 1 ms = 5.5e4 m/s³ → 1.5 √5.5e4 = 352), a gain that step never needs. (Shtessel
    et al. push α back up at a small rate η below their floor α_m; here α is held at it.)

    Attributes:
        c: surface slope (1/s): s = e2 + c e1.
        rate: the gain's rate of change (1/s).
        epsilon: β = 2 ``epsilon`` α.
        band: the band on |s| (m/s) outside which α rises.
        initial_gain: α at the start of a run.
        gain_floor: the smallest α.
        gain_ceiling: the largest α.
    """

    c: float = 100.0
    rate: float = 1000.0
    epsilon: float = 11.6
    band: float = 0.01
    initial_gain: float = 4.7
    gain_floor: float = 4.7
    gain_ceiling: float = 350.0

    def validate(self) -> None:
        check_positive(c=self.c, rate=self.rate, epsilon=self.epsilon, band=self.band,
                       gain_floor=self.gain_floor, gain_ceiling=self.gain_ceiling,
                       initial_gain=self.initial_gain)
        if self.gain_ceiling < self.gain_floor:
            raise ValueError(f"gain_ceiling must be >= gain_floor ({self.gain_floor}), got "
                             f"{self.gain_ceiling}")
        if not self.gain_floor <= self.initial_gain <= self.gain_ceiling:
            raise ValueError(f"initial_gain must lie in [gain_floor, gain_ceiling] = "
                             f"[{self.gain_floor}, {self.gain_ceiling}], got "
                             f"{self.initial_gain}")


@njit(cache=True)
def _sign(x: float) -> float:
    return 1.0 if x > 0 else (-1.0 if x < 0 else 0.0)


@njit(cache=True)
def adaptive_smc_forces(e1: np.ndarray, e2: np.ndarray, A0: np.ndarray, bias: np.ndarray,
                        r_ddot_g: np.ndarray, state: np.ndarray, parameters: np.ndarray,
                        index: np.ndarray) -> np.ndarray:
    """f = A0 (r̈_g - c e2 - α |s|^½ sign s + w) + B0ṙ + C0 (``bias`` = B0ṙ + C0), compiled;
    ``state`` = (w, α), six each; ``index`` the places of ``LAW_PARAMETERS``."""
    c = parameters[index[I_C]]
    u = np.empty(6)
    for i in range(6):
        s = e2[i] + c * e1[i]
        u[i] = r_ddot_g[i] - c * e2[i] - state[6 + i] * math.sqrt(abs(s)) * _sign(s) + state[i]
    return A0 @ u + bias


@njit(cache=True)
def adaptive_smc_update(e1: np.ndarray, e2: np.ndarray, state: np.ndarray, parameters: np.ndarray,
                        index: np.ndarray, period: float) -> np.ndarray:
    """(w, α) after one period, forward Euler: ẇ = -2εα sign(s), α̇ = rate sign(|s| - band),
    α held in [floor, ceiling]."""
    c, rate = parameters[index[I_C]], parameters[index[I_RATE]]
    epsilon, band = parameters[index[I_EPSILON]], parameters[index[I_BAND]]
    floor, ceiling = parameters[index[I_FLOOR]], parameters[index[I_CEILING]]
    new = np.empty(12)
    for i in range(6):
        s = e2[i] + c * e1[i]
        alpha = state[6 + i]
        new[i] = state[i] - period * 2.0 * epsilon * alpha * _sign(s)
        new[6 + i] = min(ceiling, max(floor, alpha + period * rate * _sign(abs(s) - band)))
    return new


class AdaptiveSmcController(PeriodicLegController):
    """Adaptive-gain super-twisting per leg, on the nominal model's equivalent control
    (Shtessel, Taleb and Plestan 2012):

        s = e2 + c e1,   f = A0 (r̈_g - c e2 + v) + B0ṙ + C0,
        v = -α |s|^½ sign(s) + w,   ẇ = -β sign(s),   β = 2εα,
        α̇ = rate · sign(|s| - band),   α in [gain_floor, gain_ceiling].

    While the gains are too small for the perturbation, |s| leaves the band and α (and β with
    it) rises until they are enough; inside the band they fall, so they stay near the least
    gains that hold the sliding mode instead of a fixed worst case. The control is continuous
    (the switching is in ẇ). The integral w and the gain α (six each; ``gain`` and
    ``integral`` read them) are Drake discrete state: w = 0 and α = the Context's
    ``initial_gain`` at initialization (every run starts from them), updated every ``period``
    s; ``period=None`` takes the closed loop's time step.

    Args:
        parameters: the adaptation's parameters; default ``AdaptiveSmcParameters()``.
        period: the update period of w and α (s); None: the closed loop's time step.

    .. pydrake_system::

        name: AdaptiveSmcController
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

    parameters_type = AdaptiveSmcParameters
    label = "ASTA"
    color = "tab:pink"

    def __init__(self, parameters: AdaptiveSmcParameters | None = None,
                 period: float | None = None) -> None:
        p = parameters or AdaptiveSmcParameters()
        super().__init__(p)
        self._index = type(p).slot_index(*LAW_PARAMETERS)
        self._declare_periodic_state(self._initial_state(float(p.initial_gain)),
                                     period)

    @staticmethod
    def _initial_state(gain: ArrayLike) -> np.ndarray:
        return np.concatenate([np.zeros(6), np.full(6, gain)])

    def integral(self, context: Context) -> np.ndarray:
        """The integral terms w in the controller's ``context``.

        Args:
            context: the controller's own Context.

        Returns:
            w (m/s², six).
        """
        return context.get_discrete_state(self._state).get_value()[:6]

    def gain(self, context: Context) -> np.ndarray:
        """The adapted gains α in the controller's ``context``.

        Args:
            context: the controller's own Context.

        Returns:
            α (six).
        """
        return context.get_discrete_state(self._state).get_value()[6:]

    def _initialize(self, context: Context, discrete_state: DiscreteValues) -> None:
        gain = self.parameter_vector(context)[self.slots["initial_gain"]]
        discrete_state.get_mutable_vector(self._state).SetFromVector(self._initial_state(gain))

    def forces(self, context: Context, e1: np.ndarray, e2: np.ndarray) -> np.ndarray:
        model = self.dynamics(context)
        return adaptive_smc_forces(e1, e2, model.A, model.B_rdot + model.C,
                                   self.desired_leg_accelerations_input.Eval(context),
                                   context.get_discrete_state(self._state).get_value(),
                                   self.parameter_vector(context), self._index)

    def _update(self, context: Context, discrete_state: DiscreteValues) -> None:
        period = cast(float, self.period)  # declared before the first update
        e1, e2 = self.next_errors(context, period)
        discrete_state.get_mutable_vector(self._state).SetFromVector(adaptive_smc_update(
            e1, e2, context.get_discrete_state(self._state).get_value(),
            self.parameter_vector(context), self._index, period))
