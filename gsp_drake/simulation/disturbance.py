"""The external wrench on the platform (paper Sec. 4, Cases 1-3) as a source system whose
magnitudes are Context parameters."""

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import ExternallyAppliedSpatialForce
from pydrake.systems.framework import BasicVector, LeafSystem

from gsp_drake.model.plant import GspPlant
from gsp_drake.simulation.scenarios import DisturbanceConfig


def disturbance_vector(config: DisturbanceConfig):
    """[torque, force, step_time, step_torque, step_force] (13,), step_time = inf if none."""
    before = np.concatenate([config.torque, config.force]).astype(float)
    if config.step_time is None:
        return np.concatenate([before, [np.inf], before])
    after = np.concatenate([config.step_torque, config.step_force]).astype(float)
    return np.concatenate([before, [float(config.step_time)], after])


class PlatformDisturbance(LeafSystem):
    """An external force/torque on the platform (at its origin, world frame): ``force`` and
    ``torque`` until ``step_time``, then ``step_force`` and ``step_torque``. The values are a
    numeric parameter (``set_config`` changes them in a Context). ``disturbance`` is
    (torque, force).

    .. pydrake_system::

        name: PlatformDisturbance
        output_ports:
        - spatial_forces
        - disturbance
    """

    def __init__(self, gsp: GspPlant, config: DisturbanceConfig):
        super().__init__()
        self._body = gsp.platform.index()
        self._parameter = self.DeclareNumericParameter(BasicVector(disturbance_vector(config)))
        prerequisites = {self.time_ticket(), self.all_parameters_ticket()}
        self.spatial_forces_output = self.DeclareAbstractOutputPort(
            "spatial_forces", lambda: AbstractValue.Make([ExternallyAppliedSpatialForce()]),
            self._calc_forces, prerequisites_of_calc=prerequisites)
        self.disturbance_output = self.DeclareVectorOutputPort(
            "disturbance", 6, self._calc_vector, prerequisites_of_calc=prerequisites)

    def set_config(self, root_context, config: DisturbanceConfig):
        """Sets the disturbance of the run in the Diagram's ``root_context``."""
        own = self.GetMyMutableContextFromRoot(root_context)
        own.get_mutable_numeric_parameter(self._parameter).SetFromVector(
            disturbance_vector(config))

    def _wrench(self, context):
        values = context.get_numeric_parameter(self._parameter).value()
        return values[7:] if context.get_time() >= values[6] else values[:6]

    def _calc_forces(self, context, output):
        wrench = self._wrench(context)
        applied = ExternallyAppliedSpatialForce()
        applied.body_index = self._body
        applied.p_BoBq_B = np.zeros(3)
        applied.F_Bq_W = SpatialForce(wrench[:3], wrench[3:])
        output.set_value([applied])

    def _calc_vector(self, context, output):
        output.SetFromVector(self._wrench(context))
