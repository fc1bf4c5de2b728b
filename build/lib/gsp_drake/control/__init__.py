"""Leg-force controllers: the ``LegController`` interface, the paper's five controllers and
their registry. Depends on ``gsp_drake.model`` (the model's typed value) and below."""

from gsp_drake.control.adaptive_pid import AdaptivePidController, AdaptivePidParameters
from gsp_drake.control.base import ControllerParameters, LegController
from gsp_drake.control.finite_time_smc import (
    FiniteTimeSmcController,
    FiniteTimeSmcParameters,
    signed_power,
)
from gsp_drake.control.linear_smc import LinearSmcController, LinearSmcParameters
from gsp_drake.control.pd import PdController, PdParameters
from gsp_drake.control.registry import (
    CONTROLLERS,
    ControllerEntry,
    controller_entry,
    controller_names,
    make_controller,
)

__all__ = ["CONTROLLERS", "AdaptivePidController", "AdaptivePidParameters",
           "ControllerEntry", "ControllerParameters", "FiniteTimeSmcController",
           "FiniteTimeSmcParameters", "LegController", "LinearSmcController",
           "LinearSmcParameters", "PdController", "PdParameters", "controller_entry",
           "controller_names", "make_controller", "signed_power"]
