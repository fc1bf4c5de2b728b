"""The controller stack: the desired trajectory, the FK estimator, the leg-space model and the
leg controller, in one Diagram of their own that reads what a platform's encoders give and
commands leg forces (the other side of the station's boundary).

    leg_lengths --> FkEstimator --pose_estimate--> LegSpaceDynamicsSystem --> controller
    leg_lengths, leg_velocities --> controller --> leg_force_command
    desired trajectory --r_g, ṙ_g, r̈_g--> controller
"""

import dataclasses

import numpy as np
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import Adder, ConstantVectorSource

from gsp_drake.control.base import LegController
from gsp_drake.geometry import GspGeometry
from gsp_drake.model.ports import ExportedPorts
from gsp_drake.stack.config import StackConfig
from gsp_drake.stack.desired_trajectory import DesiredSamples, make_desired_trajectory
from gsp_drake.stack.dynamics_model import LegSpaceDynamicsSystem
from gsp_drake.stack.estimator import FkEstimator


@dataclasses.dataclass
class ControllerStack(ExportedPorts):
    """The stack's Diagram (a subsystem of the loop) and handles to what is inside it.

    The desired trajectory, the FK estimator, the leg-space model and the controller: what a
    controller computer runs. ``pose_estimate`` and ``fk_status`` exist only with the
    estimator.

    .. pydrake_system::

        name: controller_stack
        input_ports:
        - leg_lengths
        - leg_velocities
        output_ports:
        - leg_force_command
        - desired_pose
        - pose_estimate
        - fk_status

    Attributes:
        diagram: the stack's Diagram.
        controller: the controller.
        trajectory: the desired trajectory's Diagram.
        estimator: the FK estimator (None without it).
        dynamics_model: the leg-space model system (None without it).
    """

    diagram: Diagram
    controller: LegController
    trajectory: Diagram
    estimator: FkEstimator | None
    dynamics_model: LegSpaceDynamicsSystem | None


def add_controller_stack(builder: DiagramBuilder, config: StackConfig,
                         controller: LegController, *, geometry: GspGeometry,
                         desired: DesiredSamples, with_estimator: bool) -> ControllerStack:
    """Adds the stack to ``builder``: inputs ``leg_lengths`` (the encoders' readings),
    ``leg_velocities``; outputs
    ``leg_force_command``, ``desired_pose`` and, with the estimator, ``pose_estimate`` and
    ``fk_status``. ``geometry`` is the platform the model and the estimator assume (nominal,
    or calibrated)."""
    h = config.time_step
    inner = DiagramBuilder()
    trajectory = inner.AddSystem(make_desired_trajectory(desired))
    controller.bind_loop(h)  # bind_time_step, and its failures name the status
    inner.AddNamedSystem("controller", controller)
    if np.any(geometry.leg_reading_offsets):
        # The encoders read the length less its offset: the controller compares lengths (the
        # FK estimator takes readings and adds the geometry's offsets itself).
        offsets = inner.AddNamedSystem("leg_reading_offsets",
                                       ConstantVectorSource(geometry.leg_reading_offsets.copy()))
        lengths = inner.AddNamedSystem("leg_lengths_from_readings", Adder(2, 6))
        inner.ExportInput(lengths.get_input_port(0), "leg_lengths")
        inner.Connect(offsets.get_output_port(), lengths.get_input_port(1))
        inner.Connect(lengths.get_output_port(), controller.leg_lengths_input)
    else:
        inner.ExportInput(controller.leg_lengths_input, "leg_lengths")
    inner.ExportInput(controller.leg_velocities_input, "leg_velocities")
    for name in ("desired_leg_lengths", "desired_leg_velocities", "desired_leg_accelerations"):
        inner.Connect(trajectory.GetOutputPort(name), controller.GetInputPort(name))
    estimator = dynamics = None
    if with_estimator:
        estimator = inner.AddNamedSystem(
            "fk_estimator", FkEstimator(geometry, period=h, mode=config.fk_mode))
        inner.ConnectInput("leg_lengths", estimator.leg_lengths_input)
        dynamics = inner.AddNamedSystem("dynamics_model", LegSpaceDynamicsSystem(geometry))
        inner.Connect(estimator.pose_estimate_output, dynamics.pose_estimate_input)
        inner.ConnectInput("leg_velocities", dynamics.leg_velocities_input)
        inner.Connect(dynamics.leg_space_dynamics_output, controller.leg_space_dynamics_input)
        inner.ExportOutput(estimator.pose_estimate_output, "pose_estimate")
        inner.ExportOutput(estimator.fk_status_output, "fk_status")
    inner.ExportOutput(controller.leg_forces_output, "leg_force_command")
    inner.ExportOutput(trajectory.GetOutputPort("desired_pose"), "desired_pose")
    diagram = inner.Build()
    diagram.set_name("controller_stack")
    builder.AddSystem(diagram)
    return ControllerStack(diagram, controller, trajectory, estimator, dynamics)
