"""The closed loop of a scenario: the station (the platform behind its port boundary), the
controller stack, the loggers, and running it.

    station --leg_lengths, leg_velocities--> controller stack --leg_force_command--> station

``build_closed_loop`` is ``add_station`` + ``add_controller_stack`` + loggers. Everything
that defines a run is in the Diagram or its Context: the simulated plant's masses (the
scenario's mismatch: a parameter of the plant's bodies), its assembled initial state, the FK
warm start (discrete state), the controller's parameters and the disturbance (numeric
parameters), the random generator's seed. ``ClosedLoop.apply`` is the one place that knows
which values a Context holds; a run with other such values needs a new Context, not a new
Diagram.
"""

import dataclasses
import time
from collections.abc import Callable
from typing import Any, Protocol

import numpy as np
from pydrake.geometry import Meshcat, MeshcatVisualizer, MeshcatVisualizerParams
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator
from pydrake.systems.framework import (
    Context,
    Diagram,
    DiagramBuilder,
    OutputPort,
)
from pydrake.systems.primitives import VectorLogSink

from gsp_drake.control.base import LegController
from gsp_drake.control.registry import make_controller
from gsp_drake.errors import DivergenceError
from gsp_drake.geometry import GspGeometry
from gsp_drake.model.plant import GspPlant
from gsp_drake.simulation.scenarios import ScenarioConfig, desired_samples, run_steps
from gsp_drake.simulation.view import GhostUpdater, add_scene_extras
from gsp_drake.stack.controller_stack import ControllerStack, add_controller_stack
from gsp_drake.stack.desired_trajectory import PORTS, DesiredSamples
from gsp_drake.stack.dynamics_model import LegSpaceDynamicsSystem
from gsp_drake.stack.estimator import FkEstimator
from gsp_drake.station.builder import LOOP_GAP_LIMIT_M, Station, add_station
from gsp_drake.station.context import set_mass_scale, station_context
from gsp_drake.station.disturbance import PlatformDisturbance
from gsp_drake.station.loggers import add_station_loggers
from gsp_drake.station.watchdog import LoopClosureWatchdog

__all__ = ["LOOP_GAP_LIMIT_M", "ClosedLoop", "Run", "build_closed_loop", "holds_in_context",
           "simulate"]

# Dotted scenario keys whose values a Context holds (``ClosedLoop.apply``); every other key
# changes the Diagram (``holds_in_context`` is False: a new one is built).
CONTEXT_KEYS = ("uncertainty.mass_scale", "disturbance.force", "disturbance.torque",
                "disturbance.step_force", "disturbance.step_torque")


def holds_in_context(key: str) -> bool:
    """Whether a run's value for the dotted ``key`` is set in a Context (True: the same
    Diagram serves it) or needs a Diagram of its own (a structural key: time step, faults,
    FK mode, trajectory ...). ``controller.<parameter>`` keys are Context parameters."""
    return key in CONTEXT_KEYS or key.startswith("controller.")


@dataclasses.dataclass
class ClosedLoopHandles:
    """What a ``prebuild`` callback gets: the builder's station and controller stack."""

    station: Station
    stack: ControllerStack


@dataclasses.dataclass
class ClosedLoop:
    """A built closed loop: the Diagram, its station and controller stack, handles to their
    systems, its loggers (by signal name) and the scenario it was built for. ``gsp`` is the
    simulated plant (the true platform ``station.geometry``); ``geometry`` is the platform the
    controllers' model and the FK estimator assume.

    Attributes:
        diagram: the closed loop's Diagram.
        station: the station's handles (the platform behind its ports).
        stack: the controller stack's handles.
        geometry: the platform the model and the FK estimator assume.
        controller_name: the controller's reference (or its class name).
        desired: the desired samples the run tracks.
        loggers: the loggers by signal name.
        scenario: the scenario it was built for.
    """

    diagram: Diagram
    station: Station
    stack: ControllerStack
    geometry: GspGeometry
    controller_name: str
    desired: DesiredSamples
    loggers: dict[str, VectorLogSink]
    scenario: ScenarioConfig

    @property
    def gsp(self) -> GspPlant:
        """The simulated plant's handles (the true platform)."""
        return self.station.gsp

    @property
    def controller(self) -> LegController:
        """The controller in the loop."""
        return self.stack.controller

    @property
    def estimator(self) -> FkEstimator | None:
        """The FK estimator (None when the controller runs without the model)."""
        return self.stack.estimator

    @property
    def dynamics_model(self) -> LegSpaceDynamicsSystem | None:
        """The leg-space model system (None when the controller runs without it)."""
        return self.stack.dynamics_model

    @property
    def trajectory(self) -> Diagram:
        """The desired trajectory's Diagram (its samples as Drake trajectory sources)."""
        return self.stack.trajectory

    @property
    def disturbance(self) -> PlatformDisturbance:
        """The platform disturbance (its wrench is a Context parameter)."""
        return self.station.disturbance

    @property
    def watchdog(self) -> LoopClosureWatchdog:
        """The loop-closure watchdog (stops a run whose gap exceeds the limit)."""
        return self.station.watchdog

    def default_context(self) -> Context:
        """A new Context of the scenario's run.

        The Diagram's default Context with its random generator seeded by the scenario's
        ``random_seed`` and the scenario's values applied (the mass mismatch, the drive's
        plant part: an electric drive's reflected inertia and viscous friction). A raw
        ``diagram.CreateDefaultContext()`` has the nominal plant and ideal legs.

        Returns:
            The root Context; ``Simulator(loop.diagram, context)`` gives ``simulate``'s run.
        """
        return station_context(self.diagram, self.station, self.scenario.station_config(),
                               random_seed=self.scenario.random_seed)

    def apply(self, root_context: Context, values: dict[str, Any]) -> Context:
        """Sets the values a Context holds, by dotted key.

        Args:
            root_context: the loop's root Context (changed in place).
            values: dotted key -> value: ``uncertainty.mass_scale``, ``disturbance.force``,
                ``disturbance.torque``, ``disturbance.step_force``, ``disturbance.step_torque``,
                ``controller.<parameter>``.

        Returns:
            ``root_context``.

        Raises:
            ValueError: naming a key that a Context does not hold (it needs a new Diagram:
                ``holds_in_context``) or a bad value.
        """
        structural = sorted(k for k in values if not holds_in_context(k))
        if structural:
            raise ValueError(f"{structural[0]} is not held in a Context: it needs a Diagram "
                             f"of its own (build_closed_loop with it in the scenario)")
        if "uncertainty.mass_scale" in values:
            self.set_mass_scale(root_context, values["uncertainty.mass_scale"])
        changes = {k.split(".", 1)[1]: v for k, v in values.items()
                   if k.startswith("disturbance.")}
        if changes:
            config = dataclasses.replace(self.disturbance.get_config(root_context), **changes)
            self.disturbance.set_config(root_context, config)
        parameters = {k.split(".", 1)[1]: v for k, v in values.items()
                      if k.startswith("controller.")}
        if parameters:
            self.controller.set_parameters(root_context, **parameters)
        return root_context

    def set_mass_scale(self, root_context: Context, scale: float) -> None:
        """Makes every body of the simulated plant ``scale`` x its nominal mass and inertia.

        Each body keeps its unit inertia, so this equals a plant built with those masses to
        the last bit.

        Args:
            root_context: the loop's root Context (changed in place).
            scale: the factor, in (0, MAX_MASS_SCALE] as a scenario's
                ``uncertainty.mass_scale``.

        Raises:
            ValueError: ``scale`` is not a finite number in that range.
        """
        set_mass_scale(self.gsp, root_context, scale)

    def mass_scale(self, root_context: Context) -> float:
        """The simulated platform's mass over the nominal one.

        Args:
            root_context: the loop's root Context.

        Returns:
            The scale it holds.
        """
        plant_context = self.gsp.plant.GetMyContextFromRoot(root_context)
        return self.gsp.platform.get_mass(plant_context) / self.gsp.platform.default_mass()


def check_within_stroke(desired: DesiredSamples, geometry: GspGeometry,
                        scenario: ScenarioConfig) -> None:
    """ValueError if the desired leg lengths leave the stroke at any step of the scenario."""
    low, high = geometry.stroke_limits
    r = desired.desired_leg_lengths
    outside = np.flatnonzero((r.min(axis=1) < low) | (r.max(axis=1) > high))
    if outside.size:
        k = outside[0]
        raise ValueError(f"scenario {scenario.name}: the desired leg lengths leave the stroke "
                         f"{geometry.stroke_limits} m at t = {desired.time[k]:.3f} s "
                         f"({np.round(r[k], 4)} m)")


def _check_desired(desired: object, scenario: ScenarioConfig) -> DesiredSamples:
    """Given desired samples, cut to the run's steps and one beyond; ValueError if they are
    fewer or not on the scenario's grid k · time_step."""
    if not isinstance(desired, DesiredSamples):
        raise ValueError(f"desired must be DesiredSamples, got {type(desired).__name__}")
    needed, h = run_steps(scenario) + 2, scenario.time_step
    time = np.asarray(desired.time, dtype=float)
    if len(time) < needed:
        raise ValueError(f"scenario {scenario.name}: desired samples cover {len(time)} steps; "
                         f"the run needs {needed} ({scenario.duration:g} s at {h:g} s and one "
                         "step beyond)")
    grid = np.arange(needed) * h
    if not np.allclose(time[:needed], grid, rtol=0.0, atol=1e-9 * max(1.0, grid[-1])):
        raise ValueError(f"scenario {scenario.name}: desired samples must be at t_k = k * "
                         f"{h:g} s from 0, got t = {time[0]:g}, {time[1]:g} ...")
    values = {}
    for name, size in PORTS:
        value = np.asarray(getattr(desired, name), dtype=float)
        if value.shape != (len(time), size) or not np.all(np.isfinite(value[:needed])):
            raise ValueError(f"desired.{name} must be finite ({len(time)}, {size}), got shape "
                             f"{value.shape}")
        values[name] = value[:needed]
    return DesiredSamples(time=grid, **values)


def _resolve_controller(scenario: ScenarioConfig, controller: LegController | str | None
                        ) -> tuple[LegController, str]:
    """(LegController, its name) from a name, an instance, or the scenario's controller."""
    if controller is None:
        if scenario.controller is None or not scenario.controller.name:
            raise ValueError(f"scenario {scenario.name} names no controller: give one "
                             "(`controller`) or add 'controller: {name: ...}' to it")
        return (make_controller(scenario.controller.name, **scenario.controller.parameters),
                scenario.controller.name)
    if isinstance(controller, str):
        parameters = {}
        if scenario.controller is not None and scenario.controller.name == controller:
            parameters = scenario.controller.parameters
        return make_controller(controller, **parameters), controller
    if not isinstance(controller, LegController):
        raise ValueError(f"controller must be a LegController or a name, got {controller!r}")
    return controller, type(controller).__name__


def build_closed_loop(scenario: ScenarioConfig, controller: LegController | str | None = None,
                      *, geometry: GspGeometry | None = None,
                      plant_geometry: GspGeometry | None = None,
                      with_estimator: bool | None = None, meshcat: Meshcat | None = None,
                      prebuild: Callable[[DiagramBuilder, ClosedLoopHandles],
                                         OutputPort | None] | None = None,
                      desired: DesiredSamples | None = None) -> ClosedLoop:
    """The Diagram of ``scenario`` with ``controller`` (a name or ``module:Class``, a
    ``LegController``, or None for the scenario's own).

    ``geometry``: the platform the model and the FK estimator assume (default the scenario's);
    ``plant_geometry``: the simulated (true) platform, default the same (a calibration study
    gives them apart). The FK estimator and the model are built when the controller's
    ``uses_model`` says so (``with_estimator=True`` adds them anyway). The station is built
    from the scenario's ``station_config()`` (its faults, disturbance and drives), the stack
    from its ``stack_config()``. With a ``meshcat``,
    Drake's MeshcatVisualizer shows the run live, the desired pose as a ghost platform and the
    FK estimate as a frame. ``prebuild(builder, handles)`` adds a user's own systems before
    the Diagram is built; it returns the port that drives the station's
    ``leg_force_command`` (e.g. a filter's output), or None for the controller's own.
    ``desired``: the desired samples instead of the scenario's trajectory (a cueing filter's
    poses, ``DesiredSamples.from_poses``): at every step of the run and one beyond, on the
    grid k · ``time_step`` (checked, and against the stroke, as the scenario's).

    Args:
        scenario: the run's scenario (``load_scenario``).
        controller: a controller reference, a ``LegController``, or None for the scenario's.
        geometry: the platform the model and the FK estimator assume.
        plant_geometry: the simulated platform (default: ``geometry``).
        with_estimator: add the FK estimator and the model (default: the controller's
            ``uses_model``).
        meshcat: a Meshcat to show the run in, live.
        prebuild: ``prebuild(builder, handles)`` adds systems before the Diagram is built and
            returns the port that drives the station, or None.
        desired: desired samples instead of the scenario's trajectory.

    Returns:
        The built loop; ``simulate(loop)`` runs it.

    Raises:
        ValueError: the scenario names no controller and none is given, a controller that
            uses the model without the estimator, desired samples that are short, off the
            grid or leave the stroke.
    """
    resolved, name = _resolve_controller(scenario, controller)
    geometry = geometry or scenario.load_geometry()
    if with_estimator is None:
        with_estimator = resolved.uses_model
    elif resolved.uses_model and not with_estimator:
        raise ValueError(f"{name} uses the dynamics model: it needs the FK estimator")
    desired = desired_samples(scenario, geometry) if desired is None else \
        _check_desired(desired, scenario)
    check_within_stroke(desired, plant_geometry or geometry, scenario)
    builder = DiagramBuilder()
    station = add_station(builder, scenario.station_config(),
                          geometry=plant_geometry or geometry)
    stack = add_controller_stack(builder, scenario.stack_config(), resolved, geometry=geometry,
                                 desired=desired, with_estimator=with_estimator)
    builder.Connect(station.port("leg_lengths"), stack.port("leg_lengths"))
    builder.Connect(station.port("leg_velocities"), stack.port("leg_velocities"))
    command = prebuild(builder, ClosedLoopHandles(station, stack)) if prebuild else None
    builder.Connect(command or stack.port("leg_force_command"),
                    station.port("leg_force_command"))
    loggers = _add_loggers(builder, scenario, station, stack)
    if meshcat is not None:
        _add_live_view(builder, meshcat, geometry, station, stack)
    diagram = builder.Build()
    diagram.set_name(f"gsp_{scenario.name}_{name}")
    return ClosedLoop(diagram=diagram, station=station, stack=stack, geometry=geometry,
                      controller_name=name, desired=desired, loggers=loggers,
                      scenario=scenario)


def _add_loggers(builder: DiagramBuilder, scenario: ScenarioConfig, station: Station,
                 stack: ControllerStack) -> dict[str, VectorLogSink]:
    """Loggers of what the run computes; what is known beforehand (the desired samples, the
    disturbance) or follows from the state (the leg encoders) is added by ``simulate``."""
    extra = {}
    if stack.estimator is not None:
        extra = {"pose_estimate": stack.port("pose_estimate"),
                 "fk_status": stack.port("fk_status")}
    return add_station_loggers(builder, station, time_step=scenario.time_step,
                               leg_forces=stack.port("leg_force_command"), extra=extra)


def _add_live_view(builder: DiagramBuilder, meshcat: Meshcat, geometry: GspGeometry,
                   station: Station, stack: ControllerStack) -> None:
    """Drake's MeshcatVisualizer on the station's scene graph, and the ghost and estimate."""
    MeshcatVisualizer.AddToBuilder(builder, station.port("query_object"), meshcat,
                                   MeshcatVisualizerParams())
    with_estimate = stack.estimator is not None
    add_scene_extras(meshcat, geometry, with_estimate=with_estimate)
    ghost = builder.AddNamedSystem("meshcat_ghost", GhostUpdater(
        meshcat, with_estimate=with_estimate))
    builder.Connect(stack.port("desired_pose"), ghost.desired_pose_input)
    if with_estimate:
        builder.Connect(stack.port("pose_estimate"), ghost.pose_estimate_input)


class RunLoop(Protocol):
    """What a run's loop has, whether it is a ``ClosedLoop`` or a station run over LCM
    (``hardware.station_program.HardwareStation``): what ``collect_signals`` and the run's
    metrics read."""

    diagram: Diagram
    station: Station
    geometry: GspGeometry
    controller_name: str
    desired: DesiredSamples
    loggers: dict[str, VectorLogSink]
    scenario: ScenarioConfig

    @property
    def gsp(self) -> GspPlant: ...

    @property
    def disturbance(self) -> PlatformDisturbance: ...

    def default_context(self) -> Context: ...


@dataclasses.dataclass
class Run:
    """A run: logged signals by name (``time`` first, then one row per step, up to where it
    stopped), the wall time of ``AdvanceTo``, and its ``status``: "ok", or "diverged" with the
    ``DivergenceError`` that stopped it (its time and signal). A diverged run's signals are for
    looking at what happened, not results.

    Attributes:
        loop: the loop that ran.
        signals: signal name -> (steps, size) array (``time`` first).
        wall_time_s: the wall time of ``Simulator.AdvanceTo`` (s).
        status: "ok" or "diverged".
        failure: the error that stopped a diverged run (None if it ran to the end).
    """

    loop: RunLoop
    signals: dict[str, np.ndarray]
    wall_time_s: float
    status: str = "ok"
    failure: DivergenceError | None = None


def simulate(loop: ClosedLoop, context: Context | None = None, *,
             realtime_rate: float | None = None) -> Run:
    """Runs the loop's scenario with Drake's Simulator (its ``simulator_config``) from
    ``context`` (default ``loop.default_context()``: home pose at rest, the scenario's values,
    its random seed) and collects the
    logs. A run that diverges (loop gap above 1 mm, non-finite force, no FK pose) stops at that
    step and comes back with status "diverged". ``realtime_rate`` paces it (e.g. 1.0 for a
    live view); default: as fast as it goes.

    Args:
        loop: a loop from ``build_closed_loop``.
        context: the root Context to run from (default ``loop.default_context()``).
        realtime_rate: the pace as a multiple of real time, positive; None: unpaced.

    Returns:
        The run: its signals, wall time and status.

    Raises:
        ValueError: a ``realtime_rate`` that is not positive.
        ControllerFailure: the controller's own code raised, or gave anything but six finite
            forces from finite inputs (a bug of the controller, not a divergence: no Run).
    """
    context = context or loop.default_context()
    simulator = Simulator(loop.diagram, context)
    ApplySimulatorConfig(loop.scenario.simulator_config, simulator)
    if realtime_rate is not None:
        if not (np.isfinite(realtime_rate) and realtime_rate > 0):
            raise ValueError(f"realtime rate must be positive, got {realtime_rate}")
        simulator.set_target_realtime_rate(realtime_rate)
    start = time.perf_counter()
    failure = None
    try:
        simulator.Initialize()
        simulator.AdvanceTo(loop.scenario.duration, interruptible=False)
    except DivergenceError as error:
        failure = error
    wall = time.perf_counter() - start
    return Run(loop=loop, signals=collect_signals(loop, context), wall_time_s=wall,
               status="ok" if failure is None else "diverged", failure=failure)


def collect_signals(loop: RunLoop, context: Context) -> dict[str, np.ndarray]:
    """The run's signals by name, one row per step: the logged ones, the leg encoders'
    r = r_home + q_prismatic and ṙ from the logged state, the desired samples and the
    disturbance at those steps.

    Each log is copied once, out of the Context (whose logs go with it); the desired samples
    are read-only views of ``loop.desired`` (the ``Run`` holds the loop), not copies."""
    logs = {key: logger.FindLog(context) for key, logger in loop.loggers.items()}
    n = min(log.num_samples() for log in logs.values())  # a run stopped mid-step: all alike
    signals = {"time": logs["plant_state"].sample_times()[:n].copy()}
    for key, log in logs.items():
        signals[key] = log.data()[:, :n].T.copy()  # the one copy: (n, size), C order
    state, gsp = signals["plant_state"], loop.gsp
    nq = gsp.plant.num_positions()
    lengths = state[:, gsp.prismatic_position_indices()]
    lengths += gsp.home_leg_lengths
    signals["leg_lengths"] = lengths
    signals["leg_velocities"] = state[:, nq + gsp.prismatic_velocity_indices()]
    for key in ("desired_leg_lengths", "desired_leg_velocities", "desired_leg_accelerations",
                "desired_pose"):
        view = getattr(loop.desired, key)[:n]
        view.flags.writeable = False  # the loop's samples serve every run of its Diagram
        signals[key] = view
    signals["disturbance"] = loop.disturbance.wrench_at(context, signals["time"])
    return signals
