"""The external wrench on the platform (paper Sec. 4, Cases 1-3) as a source system whose
magnitudes are Context parameters."""

import math
from typing import Any

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import ExternallyAppliedSpatialForce
from pydrake.systems.framework import BasicVector, Context, LeafSystem

from gsp_drake.model.plant import GspPlant
from gsp_drake.station.disturbance_config import DisturbanceConfig, check_disturbance


def disturbance_vector(config: DisturbanceConfig) -> np.ndarray:
    """[torque, force, step_torque, step_force] (12,); without a step both halves are equal."""
    before = np.concatenate([config.torque, config.force]).astype(float)
    if config.step_time is None:
        return np.concatenate([before, before])
    return np.concatenate([before, config.step_torque, config.step_force]).astype(float)


def _check(config: DisturbanceConfig, where: str) -> None:
    try:
        check_disturbance(config)
    except ValueError as error:
        raise ValueError(f"{where}: {error}") from None


class PlatformDisturbance(LeafSystem):
    """An external force/torque on the platform (at its origin, world frame): ``force`` and
    ``torque`` until ``step_time``, then ``step_force`` and ``step_torque``. The four values
    are a numeric parameter (``set_config`` changes them in a Context); the step is a phase
    (discrete state 0 -> 1) switched by one timed event, so the outputs are computed once per
    phase, not once per step. ``disturbance`` is (torque, force).

    The event fires at the loop step before ``step_time``: the discrete plant advances its
    state before the discrete updates of the same time, so the wrench of the step that starts
    at ``step_time`` is already the stepped one (as a function of time: t >= step_time).

    .. pydrake_system::

        name: PlatformDisturbance
        output_ports:
        - spatial_forces
        - disturbance
    """

    def __init__(self, gsp: GspPlant, config: DisturbanceConfig, time_step: float) -> None:
        super().__init__()
        _check(config, "PlatformDisturbance")
        self._body = gsp.platform.index()
        self.step_time = config.step_time
        self._parameter = self.DeclareNumericParameter(BasicVector(disturbance_vector(config)))
        switch_step = None if config.step_time is None else \
            math.ceil(config.step_time / time_step - 1e-9) - 1
        self._phase = self.DeclareDiscreteState(
            BasicVector([1.0 if switch_step is not None and switch_step < 0 else 0.0]))
        if switch_step is not None and switch_step >= 0:
            self.DeclarePeriodicDiscreteUpdateEvent(1e12, switch_step * time_step,
                                                    self._switch)
        prerequisites = {self.xd_ticket(), self.all_parameters_ticket()}
        self.spatial_forces_output = self.DeclareAbstractOutputPort(
            "spatial_forces", lambda: AbstractValue.Make([ExternallyAppliedSpatialForce()]),
            self._calc_forces, prerequisites_of_calc=prerequisites)
        self.disturbance_output = self.DeclareVectorOutputPort(
            "disturbance", 6, self._calc_vector, prerequisites_of_calc=prerequisites)

    def set_config(self, root_context: Context, config: DisturbanceConfig) -> None:
        """Sets the disturbance magnitudes of the run in the Diagram's ``root_context`` (the
        step time is fixed when the system is built). ValueError for what a scenario file
        could not hold (``check_disturbance``: 3 finite numbers per vector ...)."""
        _check(config, "PlatformDisturbance.set_config")
        if (config.step_time is None) != (self.step_time is None) or \
                (config.step_time is not None and config.step_time != self.step_time):
            raise ValueError(f"the disturbance's step_time is fixed when the loop is built "
                             f"({self.step_time}), got {config.step_time}")
        own = self.GetMyMutableContextFromRoot(root_context)
        own.get_mutable_numeric_parameter(self._parameter).SetFromVector(
            disturbance_vector(config))

    def get_config(self, root_context: Context) -> DisturbanceConfig:
        """The disturbance magnitudes held in ``root_context`` (with the built step time)."""
        own = self.GetMyContextFromRoot(root_context)
        v = own.get_numeric_parameter(self._parameter).value().tolist()
        if self.step_time is None:
            return DisturbanceConfig(force=v[3:6], torque=v[:3])
        return DisturbanceConfig(force=v[3:6], torque=v[:3], step_time=self.step_time,
                                 step_force=v[9:12], step_torque=v[6:9])

    def wrench_at(self, root_context: Context, time: np.ndarray | list[float]) -> np.ndarray:
        """(torque, force) (N, 6) at the times ``time`` of a run with the values in
        ``root_context`` (what the ``disturbance`` port gave at each step)."""
        own = self.GetMyContextFromRoot(root_context)
        values = own.get_numeric_parameter(self._parameter).value()
        after = np.asarray(time) >= (np.inf if self.step_time is None else self.step_time)
        return np.where(after[:, None], values[6:], values[:6])

    def _switch(self, context: Context, discrete_state: Any) -> None:
        discrete_state.get_mutable_vector(self._phase).SetFromVector([1.0])

    def _wrench(self, context: Context) -> np.ndarray:
        values = context.get_numeric_parameter(self._parameter).value()
        return values[6:] if context.get_discrete_state(self._phase).GetAtIndex(0) else \
            values[:6]

    def _calc_forces(self, context: Context, output: Any) -> None:
        wrench = self._wrench(context)
        applied = ExternallyAppliedSpatialForce()
        applied.body_index = self._body
        applied.p_BoBq_B = np.zeros(3)
        applied.F_Bq_W = SpatialForce(wrench[:3], wrench[3:])
        output.set_value([applied])

    def _calc_vector(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(self._wrench(context))
