"""The paper's proposed finite-time sliding-mode controller (Sec. 3.2, Eqs. (26) and (30))."""

import dataclasses
import math

import numpy as np
from numba import njit
from pydrake.systems.framework import Context

from gsp_drake.control.base import (
    ControllerParameters,
    LegController,
    check_nonnegative,
    check_positive,
    fixed,
    per_leg,
)

SWITCHING = ("sign", "saturation")
# The law's parameters, in the order of its index (``ControllerParameters.slot_index``): the
# kernel reads parameters[index[I_D0]], never a fixed position of the vector.
LAW_PARAMETERS = ("d0", "k", "m", "n", "h", "delta")
I_D0, I_K, I_M, I_N, I_H, I_DELTA = range(len(LAW_PARAMETERS))


def signed_power(x: np.ndarray | float, p: float) -> np.ndarray | float:
    """x^p for the paper's fractional powers: sign(x) |x|^p.

    Args:
        x: the base (any shape).
        p: the exponent.

    Returns:
        sign(x) |x|^p, elementwise.
    """
    return np.sign(x) * np.abs(x) ** p


@dataclasses.dataclass
class FiniteTimeSmcParameters(ControllerParameters):
    """The proposed controller's parameters (Case 1, reused in Cases 2-3). ``m``, ``n``:
    positive odd integers with 1 < m/n < 2; ``h``: surface gains (one value or six);
    ``switching`` "sign" or "saturation" (with boundary ``delta``) is fixed at build time.

    Attributes:
        d0: switching gain (m/s², the bound on the perturbation the law rejects).
        k: gain of the surface term k s.
        m: numerator of the fractional power m/n (odd).
        n: denominator of the fractional power m/n (odd).
        h: surface gain, one value or six (per leg), > 0.
        delta: the saturation's boundary layer (with ``switching="saturation"``), > 0.
        switching: "sign" or "saturation"; fixed when the controller is built.
    """

    d0: float = 48.0
    k: float = 100.0
    m: int = 5
    n: int = 3
    h: float | list[float] = per_leg(0.4)
    delta: float = 1e-6
    switching: str = fixed("sign")

    def validate(self) -> None:
        for name in ("m", "n"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float, np.number)) or \
                    not (np.isfinite(value) and float(value).is_integer() and value > 0
                    and int(value) % 2 == 1):
                raise ValueError(f"{name} must be a positive odd integer, got {value}")
        if not 1 < self.m / self.n < 2:
            raise ValueError(f"m/n must lie in (1, 2), got {self.m}/{self.n} = "
                             f"{self.m / self.n:.4g}")
        check_nonnegative(d0=self.d0, k=self.k)
        check_positive(h=self.h, delta=self.delta)
        if np.ndim(self.h) != 0 and np.shape(self.h) != (6,):
            raise ValueError(f"h must be one value or six, got {self.h}")
        if self.switching not in SWITCHING:
            raise ValueError(f"switching must be one of {SWITCHING}, got {self.switching!r}")


@njit(cache=True)
def finite_time_forces(e1: np.ndarray, e2: np.ndarray, A0: np.ndarray, bias: np.ndarray,
                       r_ddot_g: np.ndarray, parameters: np.ndarray, index: np.ndarray,
                       saturation: bool) -> np.ndarray:
    """The control law below, compiled: ``bias`` = B0 ṙ + C0, ``parameters`` the numeric
    parameter vector, ``index`` the places in it of ``LAW_PARAMETERS`` (h: the first of six)."""
    d0, k = parameters[index[I_D0]], parameters[index[I_K]]
    m, n = parameters[index[I_M]], parameters[index[I_N]]
    delta = parameters[index[I_DELTA]]
    ratio = m / n
    G = -np.linalg.solve(A0, bias) - r_ddot_g
    v = np.empty(6)
    for i in range(6):
        h = parameters[index[I_H] + i]
        a, b = e1[i], e2[i]
        atan = math.atan(a)
        one_plus = 1.0 + a * a
        sign_b = 1.0 if b > 0 else (-1.0 if b < 0 else 0.0)
        s = one_plus ** ratio * atan + h * sign_b * abs(b) ** ratio
        M_drift = (1.0 / (ratio * h)) * one_plus ** (ratio - 1.0) * \
            (1.0 + 2.0 * ratio * a * atan) * sign_b * abs(b) ** (2.0 - ratio)
        lam_s = h * abs(b) ** (ratio - 1.0) * s
        if saturation:
            switch = min(1.0, max(-1.0, lam_s / delta))
        else:
            switch = 1.0 if lam_s > 0 else (-1.0 if lam_s < 0 else 0.0)
        v[i] = M_drift + G[i] + d0 * switch + k * s
    return -(A0 @ v)


class FiniteTimeSmcController(LegController):
    """The paper's finite-time sliding-mode controller, per leg (powers are ``signed_power``):

        α = (1 + e1²)^{m/n} arctan e1,   s = α + h e2^{m/n}                       (Eq. 26)
        M = n/(m h) (1 + e1²)^{m/n - 1} (1 + (2m/n) e1 arctan e1) e2^{2 - m/n}
        G = -A0⁻¹ (B0 ṙ + C0) - r̈_g                                             (Eq. 9)
        f = -A0 (M + G) - A0 (d0 sign(Λ s) + k s),   Λ = h |e2|^{m/n - 1}         (Eq. 30)

    ``switching="saturation"`` replaces sign(x) with clip(x / δ, -1, 1).

    Args:
        parameters: the law's parameters; default ``FiniteTimeSmcParameters()`` (the
            paper's).
    """

    def __init__(self, parameters: FiniteTimeSmcParameters | None = None) -> None:
        p = parameters or FiniteTimeSmcParameters()
        super().__init__(p)
        self._saturation = p.switching == "saturation"
        self._index = type(p).slot_index(*LAW_PARAMETERS, per_leg=("h",))

    def forces(self, context: Context, e1: np.ndarray, e2: np.ndarray) -> np.ndarray:
        model = self.dynamics(context)
        return finite_time_forces(e1, e2, model.A, model.B_rdot + model.C,
                                  self.desired_leg_accelerations_input.Eval(context),
                                  self.parameter_vector(context), self._index,
                                  self._saturation)
