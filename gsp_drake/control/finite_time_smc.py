"""The paper's proposed finite-time sliding-mode controller (Sec. 3.2, Eqs. (26) and (30))."""

import dataclasses

import numpy as np

from gsp_drake.control.base import (
    ControllerParameters,
    LegController,
    check_nonnegative,
    check_positive,
    fixed,
    per_leg,
)
from gsp_drake.model.dynamics import solve_small

SWITCHING = ("sign", "saturation")


def signed_power(x, p):
    """x^p for the paper's fractional powers: sign(x) |x|^p."""
    return np.sign(x) * np.abs(x) ** p


@dataclasses.dataclass
class FiniteTimeSmcParameters(ControllerParameters):
    """The proposed controller's parameters (Case 1, reused in Cases 2-3). ``m``, ``n``:
    positive odd integers with 1 < m/n < 2; ``h``: surface gains (one value or six);
    ``switching`` "sign" or "saturation" (with boundary ``delta``) is fixed at build time."""

    d0: float = 48.0
    k: float = 100.0
    m: int = 5
    n: int = 3
    h: float | list[float] = per_leg(0.4)
    delta: float = 1e-6
    switching: str = fixed("sign")

    def validate(self):
        for name in ("m", "n"):
            value = getattr(self, name)
            if not (np.isfinite(value) and float(value).is_integer() and value > 0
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


class FiniteTimeSmcController(LegController):
    """The paper's finite-time sliding-mode controller, per leg (powers are ``signed_power``):

        α = (1 + e1²)^{m/n} arctan e1,   s = α + h e2^{m/n}                       (Eq. 26)
        M = n/(m h) (1 + e1²)^{m/n - 1} (1 + (2m/n) e1 arctan e1) e2^{2 - m/n}
        G = -A0⁻¹ (B0 ṙ + C0) - r̈_g                                             (Eq. 9)
        f = -A0 (M + G) - A0 (d0 sign(Λ s) + k s),   Λ = h |e2|^{m/n - 1}         (Eq. 30)

    ``switching="saturation"`` replaces sign(x) with clip(x / δ, -1, 1).
    """

    def __init__(self, parameters=None):
        super().__init__(parameters or FiniteTimeSmcParameters())
        self._saturation = self.parameters.switching == "saturation"

    def forces(self, context, e1, e2):
        d0, k, m, n, *rest = self.parameter_vector(context)
        h, delta = np.asarray(rest[:6]), rest[6]
        ratio = m / n
        model = self.dynamics(context)
        A0 = model.A
        r_ddot_g = self.desired_leg_accelerations_input.Eval(context)
        atan = np.arctan(e1)
        one_plus = 1.0 + e1 * e1
        s = one_plus ** ratio * atan + h * signed_power(e2, ratio)
        M_drift = (1.0 / (ratio * h)) * one_plus ** (ratio - 1.0) * \
            (1.0 + 2.0 * ratio * e1 * atan) * signed_power(e2, 2.0 - ratio)
        G = -solve_small(A0, model.B_rdot + model.C) - r_ddot_g
        lam_s = h * np.abs(e2) ** (ratio - 1.0) * s
        switch = np.clip(lam_s / delta, -1.0, 1.0) if self._saturation else np.sign(lam_s)
        return -A0 @ (M_drift + G) - A0 @ (d0 * switch + k * s)
