"""Linear sliding-mode control (the paper's LSM comparison, Sec. 4)."""

import dataclasses

import numpy as np
from pydrake.systems.framework import Context

from gsp_drake.control.base import ControllerParameters, LegController, check_nonnegative


@dataclasses.dataclass
class LinearSmcParameters(ControllerParameters):
    """The linear sliding mode's gains (the paper's, Sec. 4).

    Attributes:
        k1: surface slope (1/s): s = e2 + k1 e1.
        k2: velocity-error gain (N s/m).
        k3: switching gain (N).
    """

    k1: float = 300.0
    k2: float = 8.0
    k3: float = 30.0

    def validate(self) -> None:
        check_nonnegative(k1=self.k1, k2=self.k2, k3=self.k3)


class LinearSmcController(LegController):
    """Linear sliding mode: s = e2 + k1 e1, f = -k2 e2 - k3 sign(s).

    Args:
        parameters: the gains; default ``LinearSmcParameters()``.
    """

    uses_model = False

    def __init__(self, parameters: LinearSmcParameters | None = None) -> None:
        super().__init__(parameters or LinearSmcParameters())

    def forces(self, context: Context, e1: np.ndarray, e2: np.ndarray) -> np.ndarray:
        p, slot = self.parameter_vector(context), self.slots
        return -p[slot["k2"]] * e2 - p[slot["k3"]] * np.sign(e2 + p[slot["k1"]] * e1)
