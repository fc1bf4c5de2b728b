"""The platform as a station behind a port boundary (Drake's hardware-station pattern): the
plant, the leg drives, the leg encoders, the measurement and actuation faults, the external
disturbance and the loop-closure watchdog, in one Diagram of their own whose ports are all a
controller sees of the platform.

    leg_force_command --> [saturation] --> [failed leg] --> [drives] --> plant
    plant --> leg encoders --> [sensor faults] --> leg_lengths, leg_velocities
    plant --> watchdog --> status;  disturbance --> plant

A real platform's driver offers the same boundary: ``leg_force_command`` in; ``leg_lengths``,
``leg_velocities`` (what its encoders give), ``drive_currents`` and ``status`` out.
``platform_pose_true``, ``plant_state``, ``applied_leg_forces`` and ``loop_closure_gaps`` are
for tests and plots only (no real platform reports its true pose).
"""

import dataclasses

import numpy as np
from pydrake.systems.framework import Diagram, DiagramBuilder, InputPort, OutputPort
from pydrake.systems.primitives import (
    Adder,
    ConstantVectorSource,
    MatrixGain,
    Multiplexer,
    RandomSource,
)

from gsp_drake.geometry import GspGeometry
from gsp_drake.model.plant import GspPlant, add_gsp
from gsp_drake.model.ports import ExportedPorts
from gsp_drake.station.config import StationConfig
from gsp_drake.station.disturbance import PlatformDisturbance
from gsp_drake.station.drives.config import Drive, DrivePorts
from gsp_drake.station.faults import LegSensorFaults
from gsp_drake.station.faults_config import add_actuation_faults, add_sensor_faults
from gsp_drake.station.sensors import make_leg_sensors
from gsp_drake.station.watchdog import LoopClosureWatchdog

LOOP_GAP_LIMIT_M = 1e-3
"""The largest loop-closure gap (m) a run may reach; beyond it the run stops as diverged."""
# status = the six loop-closure gaps (m), then six flags: a leg's drive current limited (1).
STATUS_SIZE = 12


@dataclasses.dataclass
class Station(ExportedPorts):
    """The station's Diagram (a subsystem of the loop) and handles to what is inside it.

    The platform behind a port boundary: what a real platform's driver would expose.
    ``applied_leg_forces`` exists only where it differs from the command (saturation, a failed
    leg, drives); ``platform_pose_true``, ``plant_state`` and ``loop_closure_gaps`` are for
    tests, logs and plots, not for a controller.

    .. pydrake_system::

        name: station
        input_ports:
        - leg_force_command
        output_ports:
        - leg_lengths
        - leg_velocities
        - drive_currents
        - status
        - platform_pose_true
        - plant_state
        - applied_leg_forces
        - loop_closure_gaps
        - query_object

    Attributes:
        diagram: the station's Diagram.
        gsp: the simulated plant's handles.
        geometry: the true platform.
        disturbance: the platform disturbance system.
        watchdog: the loop-closure watchdog.
        sensor_faults: the sensor-fault system (None without sensor faults).
        noise: the sensor noise's RandomSource (None without noise).
        drive: the legs' drive (its kind's dataclass: ``IdealDrive``, ``ElectricDrive``).
        drives: the drive's ports in the station (an electric drive's systems).
        commanded_is_applied: no saturation, failed leg or drives between command and plant.
    """

    diagram: Diagram
    gsp: GspPlant
    geometry: GspGeometry  # the true platform
    disturbance: PlatformDisturbance
    watchdog: LoopClosureWatchdog
    sensor_faults: LegSensorFaults | None
    noise: RandomSource | None
    drive: Drive
    drives: DrivePorts
    commanded_is_applied: bool  # no saturation, failed leg or drives between them


def add_station(builder: DiagramBuilder, config: StationConfig, *, geometry: GspGeometry
                ) -> Station:
    """Adds the station of ``config`` (a scenario's ``station_config()``) on the platform
    ``geometry`` to ``builder``; returns its handles. The plant is built from the shipped SDF
    for Table 1; the mass mismatch is set in the Context (``ClosedLoop.apply``), not here.
    ``config.drives`` resolves to the legs' drive, which adds its systems between the command
    and the plant (none for ideal force sources); its plant part (reflected inertia, viscous
    friction) is set in each Context (``station_context``)."""
    h = config.time_step
    inner = DiagramBuilder()
    gsp = add_gsp(inner, geometry, time_step=h)
    gsp.set_default_pose(geometry.home_position, geometry.home_quaternion)
    plant = gsp.plant
    sensors = inner.AddSystem(make_leg_sensors(gsp))
    inner.Connect(plant.get_state_output_port(), sensors.GetInputPort("plant_state"))
    lengths = sensors.GetOutputPort("leg_lengths")
    velocities = sensors.GetOutputPort("leg_velocities")
    if np.any(geometry.leg_reading_offsets):
        # An encoder reads the true length less its offset (true = reading + offset).
        offset = inner.AddNamedSystem("leg_reading_offsets",
                                      ConstantVectorSource(-geometry.leg_reading_offsets))
        reading = inner.AddNamedSystem("leg_readings", Adder(2, 6))
        inner.Connect(lengths, reading.get_input_port(0))
        inner.Connect(offset.get_output_port(), reading.get_input_port(1))
        lengths = reading.get_output_port()
    sensor_faults, noise, lengths, velocities = add_sensor_faults(
        inner, config.faults, lengths=lengths, velocities=velocities, time_step=h,
        initial_lengths=geometry.home_leg_lengths - geometry.leg_reading_offsets)
    drive = config.drives.resolve()
    drives = drive.add(inner, gsp, time_step=h)
    command, applied = _actuation_chain(inner, add_actuation_faults(inner, config.faults),
                                        drives)
    disturbance = inner.AddNamedSystem(
        "disturbance", PlatformDisturbance(gsp, config.disturbance, time_step=h))
    inner.Connect(disturbance.spatial_forces_output,
                  plant.get_applied_spatial_force_input_port())
    watchdog = inner.AddNamedSystem("loop_closure_watchdog",
                                    LoopClosureWatchdog(gsp, limit=LOOP_GAP_LIMIT_M))
    inner.Connect(plant.get_state_output_port(), watchdog.plant_state_input)
    status = inner.AddNamedSystem("status", Multiplexer([6, 6]))
    inner.Connect(watchdog.loop_closure_gaps_output, status.get_input_port(0))
    inner.Connect(drives.current_limited_output, status.get_input_port(1))
    pose = inner.AddNamedSystem("platform_pose_true", MatrixGain(_pose_selection(gsp)))
    inner.Connect(plant.get_state_output_port(), pose.get_input_port())
    inner.ExportInput(command, "leg_force_command")
    for name, port in (("leg_lengths", lengths), ("leg_velocities", velocities),
                       ("drive_currents", drives.drive_currents_output),
                       ("status", status.get_output_port()),
                       ("platform_pose_true", pose.get_output_port()),
                       ("plant_state", plant.get_state_output_port()),
                       ("applied_leg_forces", applied),
                       ("loop_closure_gaps", watchdog.loop_closure_gaps_output),
                       ("query_object", gsp.scene_graph.get_query_output_port())):
        if port is not None:  # applied_leg_forces: only where they differ from the command
            inner.ExportOutput(port, name)
    diagram = inner.Build()
    diagram.set_name("station")
    builder.AddSystem(diagram)
    return Station(diagram, gsp, geometry, disturbance, watchdog, sensor_faults, noise,
                   drive, drives, applied is None)


def _actuation_chain(builder: DiagramBuilder, faults: list[tuple[InputPort, OutputPort]],
                     drives: DrivePorts) -> tuple[InputPort, OutputPort | None]:
    """(the command's input port, the port of the forces the plant gets, or None when the
    command is what the plant gets): the actuation faults' systems (``faults``: each one's
    input and output, in order) and then the drives, connected in a chain."""
    stages = [*faults, (drives.leg_force_command_input, drives.applied_leg_forces_output)]
    command, applied = stages[0]
    for input_port, output_port in stages[1:]:
        builder.Connect(applied, input_port)
        if output_port is not None:
            applied = output_port
    return command, applied


def _pose_selection(gsp: GspPlant) -> np.ndarray:
    """The matrix taking the plant state to (x, y, z, qw, qx, qy, qz) of the platform."""
    plant = gsp.plant
    select = np.zeros((7, plant.num_multibody_states()))
    index = gsp.platform_position_indices  # quaternion w-x-y-z, then p_WPo
    for row, column in enumerate([*index[4:], *index[:4]]):
        select[row, column] = 1.0
    return select
