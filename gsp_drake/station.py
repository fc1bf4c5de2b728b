"""The closed-loop Diagram: plant, leg sensors, desired leg trajectory, FK estimator,
leg-space dynamics model, controller, disturbance and loggers; and running it.

    plant --state--> leg_sensors --r, ṙ--> controller --leg_forces--> plant
    leg_sensors --r--> FkEstimator --pose_estimate--> LegSpaceDynamicsSystem --> controller
    DesiredLegTrajectory --r_g, ṙ_g, r̈_g--> controller
    PlatformDisturbance --spatial_forces--> plant
"""

import dataclasses
import time

import numpy as np
from pydrake.multibody.tree import SpatialInertia
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput

from gsp_drake.controllers import INPUTS, LegController, make_controller
from gsp_drake.geometry import GspGeometry
from gsp_drake.model import add_gsp
from gsp_drake.systems import (
    DesiredLegTrajectory,
    FkEstimator,
    LegSpaceDynamicsSystem,
    LoopClosureWatchdog,
    PlatformDisturbance,
    make_leg_sensors,
)
from gsp_drake.trajectories import PoseTrajectory

LOOP_GAP_LIMIT_M = 1e-3


@dataclasses.dataclass
class Station:
    diagram: object
    gsp: object
    controller: object
    estimator: object
    trajectory: object
    disturbance: object
    loggers: dict
    scenario: object


def check_within_stroke(trajectory, scenario):
    """ValueError if the desired leg lengths leave the stroke at any step of the scenario."""
    low, high = trajectory.geometry.stroke_limits
    for t in np.arange(0.0, scenario.duration + 0.5 * scenario.time_step, scenario.time_step):
        r = trajectory.evaluate(t)[0]
        if r.min() < low or r.max() > high:
            raise ValueError(f"scenario {scenario.name}: the desired leg lengths leave the stroke "
                             f"{trajectory.geometry.stroke_limits} m at t = {t:.3f} s "
                             f"({np.round(r, 4)} m)")


def build_station(scenario, controller, geometry=None, with_estimator=None):
    """The Diagram of ``scenario`` with ``controller`` (a name or a ``LegController``).

    The FK estimator and the model are built when the controller's ``uses_model`` says so
    (``with_estimator=True`` adds them anyway, e.g. to log the estimate under PD); without
    them ``leg_space_dynamics`` is fed zeros.
    """
    geometry = geometry or GspGeometry.default()
    if isinstance(controller, str):
        name = controller
        controller = make_controller(controller)
    else:
        name = type(controller).__name__
    if not isinstance(controller, LegController):
        raise ValueError(f"controller must be a LegController or a name, got {controller!r}")
    if with_estimator is None:
        with_estimator = controller.uses_model
    elif controller.uses_model and not with_estimator:
        raise ValueError(f"{name} uses the dynamics model: it needs the FK estimator")
    desired = PoseTrajectory(geometry, scenario.trajectory)
    check_within_stroke(desired, scenario)
    builder = DiagramBuilder()
    gsp = add_gsp(builder, geometry, time_step=scenario.time_step)
    plant = gsp.plant
    sensors = builder.AddSystem(make_leg_sensors(gsp))
    builder.Connect(plant.get_state_output_port(), sensors.get_input_port())
    trajectory = builder.AddNamedSystem(
        "desired_trajectory", DesiredLegTrajectory(desired))
    builder.AddNamedSystem("controller", controller)
    builder.Connect(sensors.GetOutputPort("leg_lengths"),
                    controller.GetInputPort("leg_lengths"))
    builder.Connect(sensors.GetOutputPort("leg_velocities"),
                    controller.GetInputPort("leg_velocities"))
    for port in INPUTS[2:]:
        builder.Connect(trajectory.GetOutputPort(port), controller.GetInputPort(port))
    estimator = None
    if with_estimator:
        estimator = builder.AddNamedSystem(
            "fk_estimator", FkEstimator(geometry, mode=scenario.fk_mode))
        builder.Connect(sensors.GetOutputPort("leg_lengths"), estimator.get_input_port())
        dynamics = builder.AddNamedSystem("dynamics_model", LegSpaceDynamicsSystem(geometry))
        builder.Connect(estimator.GetOutputPort("pose_estimate"),
                        dynamics.GetInputPort("pose_estimate"))
        builder.Connect(sensors.GetOutputPort("leg_velocities"),
                        dynamics.GetInputPort("leg_velocities"))
        builder.Connect(dynamics.get_output_port(), controller.GetInputPort("leg_space_dynamics"))
    else:
        zeros = builder.AddNamedSystem("no_model", ConstantVectorSource(np.zeros(48)))
        builder.Connect(zeros.get_output_port(), controller.GetInputPort("leg_space_dynamics"))
    builder.Connect(controller.GetOutputPort("leg_forces"), plant.get_actuation_input_port())
    d = scenario.disturbance
    disturbance = builder.AddNamedSystem("disturbance", PlatformDisturbance(
        gsp, d.force, d.torque, d.step_time, d.step_force, d.step_torque))
    builder.Connect(disturbance.GetOutputPort("spatial_forces"),
                    plant.get_applied_spatial_force_input_port())
    watchdog = builder.AddNamedSystem("loop_closure_watchdog",
                                      LoopClosureWatchdog(gsp, limit=LOOP_GAP_LIMIT_M))
    builder.Connect(plant.get_body_poses_output_port(), watchdog.get_input_port())
    h = scenario.time_step
    loggers = {
        "leg_lengths": sensors.GetOutputPort("leg_lengths"),
        "leg_velocities": sensors.GetOutputPort("leg_velocities"),
        "desired_leg_lengths": trajectory.GetOutputPort("desired_leg_lengths"),
        "desired_leg_velocities": trajectory.GetOutputPort("desired_leg_velocities"),
        "desired_pose": trajectory.GetOutputPort("desired_pose"),
        "leg_forces": controller.GetOutputPort("leg_forces"),
        "plant_state": plant.get_state_output_port(),
        "disturbance": disturbance.GetOutputPort("disturbance"),
    }
    if estimator is not None:
        loggers["pose_estimate"] = estimator.GetOutputPort("pose_estimate")
        loggers["fk_status"] = estimator.GetOutputPort("fk_status")
    loggers = {key: LogVectorOutput(port, builder, publish_period=h)
               for key, port in loggers.items()}
    diagram = builder.Build()
    diagram.set_name(f"gsp_{scenario.name}_{name}")
    return Station(diagram, gsp, controller, estimator, trajectory, disturbance, loggers,
                   scenario)


def set_plant_uncertainty(station, context):
    """Scales every body's mass and inertia in the simulated plant by the scenario's
    ``uncertainty.mass_scale`` (the controller's model keeps the nominal values)."""
    scale = station.scenario.uncertainty.mass_scale
    gsp = station.gsp
    plant_context = gsp.plant.GetMyMutableContextFromRoot(context)
    for body in [gsp.platform, *gsp.lower, *gsp.upper]:
        M = body.default_spatial_inertia()
        body.SetSpatialInertiaInBodyFrame(plant_context, SpatialInertia(
            scale * M.get_mass(), M.get_com(), M.get_unit_inertia()))


@dataclasses.dataclass
class Run:
    """A finished run: logged signals (time first) and the wall time of AdvanceTo."""

    station: Station
    signals: dict
    wall_time_s: float


def simulate(station, context=None):
    """Runs the scenario from the home pose at rest; raises RuntimeError naming the time and
    the signal if the run diverges (FK failure, non-finite force: where they are computed; loop
    gap > 1 mm: ``LoopClosureWatchdog``, every 10 ms)."""
    scenario, gsp = station.scenario, station.gsp
    diagram = station.diagram
    context = context or diagram.CreateDefaultContext()
    set_plant_uncertainty(station, context)
    plant_context = gsp.plant.GetMyMutableContextFromRoot(context)
    gsp.assemble(plant_context, gsp.geometry.home_position, gsp.geometry.home_quaternion)
    simulator = Simulator(diagram, context)
    simulator.Initialize()
    start = time.perf_counter()
    simulator.AdvanceTo(scenario.duration)
    wall = time.perf_counter() - start
    signals = {}
    for key, logger in station.loggers.items():
        log = logger.FindLog(context)
        signals[key] = log.data().T.copy()
        signals["time"] = log.sample_times().copy()
    return Run(station=station, signals=signals, wall_time_s=wall)
