"""The leg encoders of the closed loop."""

import numpy as np
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import Adder, ConstantVectorSource, MatrixGain

from gsp_drake.model.plant import GspPlant


def make_leg_sensors(gsp: GspPlant) -> Diagram:
    """What leg encoders measure: r = r_home + q_prismatic and ṙ, from the plant state, as a
    Diagram of Drake primitives (so the 1 kHz loop spends no Python on it).

    .. pydrake_system::

        name: leg_sensors
        input_ports:
        - plant_state
        output_ports:
        - leg_lengths
        - leg_velocities
    """
    plant = gsp.plant
    nq, nv = plant.num_positions(), plant.num_velocities()
    select_q = np.zeros((6, nq + nv))
    select_q[np.arange(6), gsp.prismatic_position_indices()] = 1.0
    select_v = np.zeros((6, nq + nv))
    select_v[np.arange(6), nq + gsp.prismatic_velocity_indices()] = 1.0
    builder = DiagramBuilder()
    extension = builder.AddNamedSystem("prismatic_positions", MatrixGain(select_q))
    velocity = builder.AddNamedSystem("prismatic_velocities", MatrixGain(select_v))
    home = builder.AddNamedSystem("home_leg_lengths",
                                  ConstantVectorSource(gsp.home_leg_lengths.copy()))
    lengths = builder.AddNamedSystem("add_home", Adder(2, 6))
    builder.Connect(extension.get_output_port(), lengths.get_input_port(0))
    builder.Connect(home.get_output_port(), lengths.get_input_port(1))
    builder.ExportInput(extension.get_input_port(), "plant_state")
    builder.ConnectInput("plant_state", velocity.get_input_port())
    builder.ExportOutput(lengths.get_output_port(), "leg_lengths")
    builder.ExportOutput(velocity.get_output_port(), "leg_velocities")
    diagram = builder.Build()
    diagram.set_name("leg_sensors")
    return diagram
