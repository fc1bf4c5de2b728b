"""The controllers' nominal model as a system of the closed loop."""

from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem

from gsp_drake.geometry import GspGeometry
from gsp_drake.model.dynamics import LegSpaceDynamics


class LegSpaceDynamicsSystem(LeafSystem):
    """The nominal model A0, B0 ṙ, C0 (a ``LegSpaceTerms``) at the estimated pose and the
    measured leg velocities, from a control-model plant of the nominal ``geometry``.

    .. pydrake_system::

        name: LegSpaceDynamicsSystem
        input_ports:
        - pose_estimate
        - leg_velocities
        output_ports:
        - leg_space_dynamics
    """

    def __init__(self, geometry: GspGeometry):
        super().__init__()
        self.model = LegSpaceDynamics(geometry)
        self.pose_estimate_input = self.DeclareVectorInputPort("pose_estimate", 7)
        self.leg_velocities_input = self.DeclareVectorInputPort("leg_velocities", 6)
        home = self.model.evaluate(geometry.home_position, geometry.home_quaternion,
                                   [0.0] * 6)
        self.leg_space_dynamics_output = self.DeclareAbstractOutputPort(
            "leg_space_dynamics", lambda: AbstractValue.Make(home), self._calc,
            prerequisites_of_calc={self.all_input_ports_ticket()})

    def _calc(self, context, output):
        pose = self.pose_estimate_input.Eval(context)
        output.set_value(self.model.evaluate(pose[:3], pose[3:],
                                             self.leg_velocities_input.Eval(context)))
