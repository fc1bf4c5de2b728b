"""PD on the leg errors (the paper's baseline, Sec. 4)."""

import dataclasses

import numpy as np
from pydrake.systems.framework import Context

from gsp_drake.control.base import ControllerParameters, LegController, check_nonnegative


@dataclasses.dataclass
class PdParameters(ControllerParameters):
    """The PD gains (the paper's, Sec. 4).

    Attributes:
        kp: proportional gain (N/m), >= 0.
        kd: derivative gain (N s/m), >= 0.
    """

    kp: float = 500.0
    kd: float = 10.0

    def validate(self) -> None:
        check_nonnegative(kp=self.kp, kd=self.kd)


class PdController(LegController):
    """PD on the leg errors: f = -K_p e1 - K_d e2 (no gravity compensation, as in the paper).

    Args:
        parameters: the gains; default ``PdParameters()``.
    """

    uses_model = False

    def __init__(self, parameters: PdParameters | None = None) -> None:
        super().__init__(parameters or PdParameters())

    def forces(self, context: Context, e1: np.ndarray, e2: np.ndarray) -> np.ndarray:
        p, slot = self.parameter_vector(context), self.slots
        return -p[slot["kp"]] * e1 - p[slot["kd"]] * e2
