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
from pydrake.common import RandomDistribution
from pydrake.systems.framework import Diagram, DiagramBuilder, InputPort, OutputPort
from pydrake.systems.primitives import (
    Adder,
    ConstantVectorSource,
    MatrixGain,
    Multiplexer,
    RandomSource,
    Saturation,
)

from gsp_drake.geometry import GspGeometry
from gsp_drake.model.plant import GspPlant, add_gsp
from gsp_drake.station.config import StationConfig
from gsp_drake.station.disturbance import PlatformDisturbance
from gsp_drake.station.drives.config import DriveParameters
from gsp_drake.station.drives.electric import DriveSystems, add_drives
from gsp_drake.station.faults import FailedLeg, LegSensorFaults
from gsp_drake.station.sensors import make_leg_sensors
from gsp_drake.station.watchdog import LoopClosureWatchdog

LOOP_GAP_LIMIT_M = 1e-3
"""The largest loop-closure gap (m) a run may reach; beyond it the run stops as diverged."""
# status = the six loop-closure gaps (m), then six flags: a leg's drive current limited (1).
STATUS_SIZE = 12


@dataclasses.dataclass
class Station:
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
        drives: the electric drives' systems (None: ideal force sources).
        commanded_is_applied: no saturation, failed leg or drives between command and plant.
    """

    diagram: Diagram
    gsp: GspPlant
    geometry: GspGeometry  # the true platform
    disturbance: PlatformDisturbance
    watchdog: LoopClosureWatchdog
    sensor_faults: LegSensorFaults | None
    noise: RandomSource | None
    drives: DriveSystems | None  # None: ideal force sources
    commanded_is_applied: bool  # no saturation, failed leg or drives between them

    def port(self, name: str) -> InputPort | OutputPort:
        """An exported port of the station by name.

        Args:
            name: an input or output port's name (see the block above).

        Returns:
            The Diagram's port.
        """
        if self.diagram.HasInputPort(name):
            return self.diagram.GetInputPort(name)
        return self.diagram.GetOutputPort(name)


def add_station(builder: DiagramBuilder, config: StationConfig, *, geometry: GspGeometry,
                drives: DriveParameters | None = None) -> Station:
    """Adds the station of ``config`` (a scenario's ``station_config()``) on the platform
    ``geometry`` to ``builder``; returns its handles. The plant is built from the shipped SDF
    for Table 1; the mass mismatch is set in the Context (``ClosedLoop.apply``), not here.
    ``drives`` (``station.drives.config.DriveParameters``) puts electric drives between the
    command and the plant; None: ideal force sources. The drives' plant part (reflected
    inertia, viscous friction) is set in each Context (``ClosedLoop.default_context``)."""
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
    faults = config.faults
    sensor_faults = noise = None
    if faults.sensor_noise_std or faults.sensor_faults() or faults.sensor_delay_steps:
        sensor_faults = inner.AddNamedSystem("leg_sensor_faults", LegSensorFaults(
            faults, h, geometry.home_leg_lengths - geometry.leg_reading_offsets))
        inner.Connect(lengths, sensor_faults.leg_lengths_input)
        inner.Connect(velocities, sensor_faults.leg_velocities_input)
        if faults.sensor_noise_std:
            noise = inner.AddNamedSystem("sensor_noise", RandomSource(
                RandomDistribution.kGaussian, 6, sampling_interval_sec=h))
            inner.Connect(noise.get_output_port(), sensor_faults.noise_input)
        else:
            zeros = inner.AddNamedSystem("no_noise", ConstantVectorSource(np.zeros(6)))
            inner.Connect(zeros.get_output_port(), sensor_faults.noise_input)
        lengths = sensor_faults.measured_leg_lengths_output
        velocities = sensor_faults.measured_leg_velocities_output
    drive_systems = add_drives(inner, gsp, drives, time_step=h)
    command, applied = _actuation_chain(inner, config, gsp, drive_systems)
    disturbance = inner.AddNamedSystem(
        "disturbance", PlatformDisturbance(gsp, config.disturbance, time_step=h))
    inner.Connect(disturbance.spatial_forces_output,
                  plant.get_applied_spatial_force_input_port())
    watchdog = inner.AddNamedSystem("loop_closure_watchdog",
                                    LoopClosureWatchdog(gsp, limit=LOOP_GAP_LIMIT_M))
    inner.Connect(plant.get_state_output_port(), watchdog.plant_state_input)
    currents, limited = _drive_outputs(inner, drive_systems)
    status = inner.AddNamedSystem("status", Multiplexer([6, 6]))
    inner.Connect(watchdog.loop_closure_gaps_output, status.get_input_port(0))
    inner.Connect(limited, status.get_input_port(1))
    pose = inner.AddNamedSystem("platform_pose_true", MatrixGain(_pose_selection(gsp)))
    inner.Connect(plant.get_state_output_port(), pose.get_input_port())
    inner.ExportInput(command, "leg_force_command")
    for name, port in (("leg_lengths", lengths), ("leg_velocities", velocities),
                       ("drive_currents", currents), ("status", status.get_output_port()),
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
                   drive_systems, applied is None)


def _actuation_chain(builder, config, gsp, drives):
    """(the command's input port, the port of the forces the plant gets, or None when the
    command is what the plant gets): force saturation, a failed leg and the drives, each only
    where the config has it."""
    faults = config.faults
    command = applied = None

    def chain(input_port, output_port):
        nonlocal command, applied
        if command is None:
            command = input_port
        else:
            builder.Connect(applied, input_port)
        applied = output_port

    if faults.force_saturation is not None:
        limit = np.full(6, float(faults.force_saturation))
        saturation = builder.AddNamedSystem("force_saturation", Saturation(-limit, limit))
        chain(saturation.get_input_port(), saturation.get_output_port())
    if faults.failed_leg is not None:
        failed = builder.AddNamedSystem("failed_leg",
                                        FailedLeg(faults.failed_leg, faults.failed_time))
        chain(failed.leg_forces_input, failed.applied_leg_forces_output)
    if drives is not None:  # the drives connect themselves to the plant's actuation
        systems = drives
        chain(systems.leg_force_command_input, systems.applied_leg_forces_output)
        return command, applied
    if command is None:
        return gsp.plant.get_actuation_input_port(), None
    builder.Connect(applied, gsp.plant.get_actuation_input_port())
    return command, applied


def _drive_outputs(builder, drives):
    """(drive_currents, current_limited) ports: the drives', or zeros for ideal legs."""
    if drives is not None:
        return drives.drive_currents_output, drives.current_limited_output
    zeros = builder.AddNamedSystem("ideal_drives", ConstantVectorSource(np.zeros(6)))
    return zeros.get_output_port(), zeros.get_output_port()


def _pose_selection(gsp):
    """The matrix taking the plant state to (x, y, z, qw, qx, qy, qz) of the platform."""
    plant = gsp.plant
    select = np.zeros((7, plant.num_multibody_states()))
    index = gsp.platform_position_indices  # quaternion w-x-y-z, then p_WPo
    for row, column in enumerate([*index[4:], *index[:4]]):
        select[row, column] = 1.0
    return select
