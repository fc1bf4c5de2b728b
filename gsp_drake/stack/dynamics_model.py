"""The controllers' nominal model as a system of the closed loop."""

from typing import Any

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import Context, LeafSystem

from gsp_drake.geometry import GspGeometry
from gsp_drake.model.dynamics import CompiledLegSpaceModel, LegSpaceTerms, make_leg_space_model


class LegSpaceDynamicsSystem(LeafSystem):
    """The nominal model A0, B0 ṙ, C0 (a ``LegSpaceTerms``) at the estimated pose and the
    measured leg velocities, for the nominal ``geometry`` (``make_leg_space_model``: compiled
    closed form for slender legs, else the control plant's).

    .. pydrake_system::

        name: LegSpaceDynamicsSystem
        input_ports:
        - pose_estimate
        - leg_velocities
        output_ports:
        - leg_space_dynamics
    """

    def __init__(self, geometry: GspGeometry) -> None:
        super().__init__()
        self.model = make_leg_space_model(geometry)
        model = self.model
        self._compiled = model if isinstance(model, CompiledLegSpaceModel) else None
        self.pose_estimate_input = self.DeclareVectorInputPort("pose_estimate", 7)
        self.leg_velocities_input = self.DeclareVectorInputPort("leg_velocities", 6)
        self.leg_space_dynamics_output = self.DeclareAbstractOutputPort(
            "leg_space_dynamics", lambda: AbstractValue.Make(_terms_on(np.zeros((8, 6)))),
            self._calc, prerequisites_of_calc={self.all_input_ports_ticket()})

    def _calc(self, context: Context, output: Any) -> None:
        pose = self.pose_estimate_input.Eval(context)
        r_dot = self.leg_velocities_input.Eval(context)
        if self._compiled is not None:
            # Written in place into the value's own buffer: no new Python objects per step.
            terms = output.get_mutable_value()
            self._compiled.evaluate_into(pose[:3], pose[3:], r_dot, terms.buffer)
        else:
            output.set_value(self.model.evaluate(pose[:3], pose[3:], r_dot))


def _terms_on(buffer: np.ndarray) -> LegSpaceTerms:
    """``LegSpaceTerms`` whose arrays are the rows of one (8, 6) buffer (A, B ṙ, C)."""
    return LegSpaceTerms(A=buffer[:6], B_rdot=buffer[6], C=buffer[7], buffer=buffer)
