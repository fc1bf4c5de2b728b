"""The desired leg trajectory of a scenario as a source system."""

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem, ValueProducer

from gsp_drake.kinematics.trajectories import PoseTrajectory


class DesiredLegTrajectory(LeafSystem):
    """A ``PoseTrajectory`` through inverse kinematics: r_g, ṙ_g, r̈_g with exact derivatives,
    and the desired pose (p, quaternion w-x-y-z). One evaluation per time serves all four ports
    (a cache entry on time).

    .. pydrake_system::

        name: DesiredLegTrajectory
        output_ports:
        - desired_leg_lengths
        - desired_leg_velocities
        - desired_leg_accelerations
        - desired_pose
    """

    def __init__(self, trajectory: PoseTrajectory):
        super().__init__()
        self.trajectory = trajectory
        self._sample = self.DeclareCacheEntry(
            "desired_sample", ValueProducer(
                allocate=lambda: AbstractValue.Make(trajectory.evaluate(0.0)),
                calc=self._calc_sample),
            prerequisites_of_calc={self.time_ticket()})
        prerequisites = {self._sample.ticket()}
        self.desired_leg_lengths_output = self.DeclareVectorOutputPort(
            "desired_leg_lengths", 6, self._calc_lengths, prerequisites_of_calc=prerequisites)
        self.desired_leg_velocities_output = self.DeclareVectorOutputPort(
            "desired_leg_velocities", 6, self._calc_velocities,
            prerequisites_of_calc=prerequisites)
        self.desired_leg_accelerations_output = self.DeclareVectorOutputPort(
            "desired_leg_accelerations", 6, self._calc_accelerations,
            prerequisites_of_calc=prerequisites)
        self.desired_pose_output = self.DeclareVectorOutputPort(
            "desired_pose", 7, self._calc_pose, prerequisites_of_calc=prerequisites)

    def _calc_sample(self, context, value):
        value.set_value(self.trajectory.evaluate(context.get_time()))

    def _calc_lengths(self, context, output):
        output.SetFromVector(self._sample.Eval(context)[0])

    def _calc_velocities(self, context, output):
        output.SetFromVector(self._sample.Eval(context)[1])

    def _calc_accelerations(self, context, output):
        output.SetFromVector(self._sample.Eval(context)[2])

    def _calc_pose(self, context, output):
        sample = self._sample.Eval(context)
        output.SetFromVector(np.concatenate([sample[3], sample[4]]))
