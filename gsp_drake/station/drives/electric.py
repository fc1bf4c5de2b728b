"""Electric leg drives: per leg a brushless motor on a ball screw, between the controller's
leg forces and the plant.

    leg_force_command --Gain 1/force_per_amp--> current command
        --current loop (discrete first-order LinearSystem)--> loop current
        --ElectricLegDrives (current limit, Coulomb friction; compiled)--> applied_leg_forces
        --> plant actuation

What Drake models itself stays in the plant, set in a Context by ``ElectricDrive.apply``:
the motor's rotor inertia reflected through the screw, J (2π/lead)² / η, as each prismatic
actuator's ``rotor_inertia`` (J/η) and ``gear_ratio`` (2π/lead, rad/m), and the viscous
friction as the prismatic joint's damping (N s/m). Drake applies the gear ratio to the
reflected inertia only: the actuation input stays a force along the joint (N), which a test
checks. The controllers still command leg forces and their model stays nominal (ideal legs);
``DriveParameters`` holds the drives' nominal terms for a controller that wants them.

``ElectricDrive`` is the kind ``drives: {kind: electric}`` resolves to (the numbers of
``DEFAULT_DRIVE_PRESET``; ``{kind: electric, preset: NAME}`` those of ``presets/NAME.yaml``,
each cited there; any number given overrides the preset's): it adds these systems to the
station, sets the plant's part in a Context, adds the reflected inertia to the hold's and
reports the current-limit events of a run. ``drives: {kind: ideal}`` (the default,
``ideal.IdealDrive``) adds nothing and changes nothing: today's force source.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, ClassVar

import numpy as np
from numba import njit
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import PrismaticJoint
from pydrake.systems.framework import (
    Context,
    DiagramBuilder,
    InputPort,
    LeafSystem,
    OutputPort,
)
from pydrake.systems.primitives import Gain, LinearSystem

from gsp_drake.checks import is_finite_number
from gsp_drake.errors import DivergenceError, shorten
from gsp_drake.model.plant import GspPlant
from gsp_drake.station.drives.base import DriveSection, joint_actuators
from gsp_drake.station.drives.parameters import (
    DEFAULT_DRIVE_PRESET,
    DRIVE_NUMBERS,
    STICK_STIFFNESS,
    DriveParameters,
    check_drive_number,
    drive_preset_names,
    load_drive_preset,
)

__all__ = ["DriveSystems", "ElectricDrive", "ElectricLegDrives", "add_leg_drives",
           "apply_leg_drive_parameters", "current_limit_events", "set_leg_drive_defaults"]


# --- The plant's part: reflected inertia and viscous friction in a Context ------------------

def apply_leg_drive_parameters(plant: MultibodyPlant, joints: list[PrismaticJoint],
                               plant_context: Context, params: DriveParameters) -> None:
    """Sets, in ``plant_context``, each joint's actuator rotor inertia J/η and gear ratio
    2π/lead (reflected inertia J (2π/lead)²/η) and the joint's damping (the viscous
    friction). Context-level: the plant stays as loaded from its SDF (a prismatic joint's
    default damping cannot change after Finalize); ``restore_leg_drive_defaults`` (ideal
    drives) sets the plant's own values back."""
    for joint, actuator in zip(joints, joint_actuators(plant, joints)):
        actuator.SetRotorInertia(plant_context, params.rotor_inertia / params.efficiency)
        actuator.SetGearRatio(plant_context, params.gear_ratio)
        joint.SetDamping(plant_context, params.viscous_friction)


def set_leg_drive_defaults(plant: MultibodyPlant, joints: list[PrismaticJoint],
                           params: DriveParameters) -> None:
    """The same numbers as the plant's defaults, so that every new Context has them: for a
    plant not yet finalized (Drake aborts the process, it raises nothing, on a prismatic
    joint's ``set_default_damping`` after Finalize, hence the ValueError here). The actuators
    must exist already. For a plant built and finalized elsewhere use
    ``apply_leg_drive_parameters`` on each Context."""
    if plant.is_finalized():
        raise ValueError("set_leg_drive_defaults: the plant is finalized; a joint's default "
                         "damping can only be set before Finalize (use "
                         "apply_leg_drive_parameters on the Context instead)")
    for joint, actuator in zip(joints, joint_actuators(plant, joints)):
        actuator.set_default_rotor_inertia(params.rotor_inertia / params.efficiency)
        actuator.set_default_gear_ratio(params.gear_ratio)
        joint.set_default_damping(params.viscous_friction)


# --- The compiled drive system: current limit and Coulomb friction --------------------------

@njit(cache=True)
def drive_step(current: np.ndarray, state: np.ndarray, anchor: np.ndarray,
               position_index: np.ndarray, velocity_index: np.ndarray,
               force_per_amp: np.ndarray, current_limit: np.ndarray, coulomb: np.ndarray,
               stick_damping: np.ndarray, stick_stiffness: np.ndarray,
               presliding: np.ndarray, forces: np.ndarray, currents: np.ndarray,
               limited: np.ndarray) -> bool:
    """One step of the drives, compiled. Per leg: the stick anchor follows the leg where it is
    more than the presliding range F_c/k from it (``anchor``, updated in place); then the
    applied force (N), the limited current (A) and whether the limit clipped it (0/1) into
    ``forces``, ``currents``, ``limited``. Returns whether every force is finite.

    The loop current is clipped to ± the limit; the motor force is force_per_amp x that; the
    friction is the force in [-F_c, F_c] nearest to the one that holds the leg this step:
    -(motor force + m/h ṙ + k (q - anchor))."""
    finite = True
    for i in range(current.shape[0]):
        q = state[position_index[i]]
        z = min(max(q - anchor[i], -presliding[i]), presliding[i])
        anchor[i] = q - z
        c = current[i]
        clipped = 0.0
        if c > current_limit[i]:
            c = current_limit[i]
            clipped = 1.0
        elif c < -current_limit[i]:
            c = -current_limit[i]
            clipped = 1.0
        motor = force_per_amp[i] * c
        hold = -(motor + stick_damping[i] * state[velocity_index[i]] + stick_stiffness[i] * z)
        force = motor + min(max(hold, -coulomb[i]), coulomb[i])
        if not math.isfinite(force):
            finite = False
        forces[i] = force
        currents[i] = c
        limited[i] = clipped
    return finite


class ElectricLegDrives(LeafSystem):
    """The part of n electric leg drives Drake has no element for: the current limit and the
    Coulomb friction, one compiled kernel in one discrete update a step (no Calc: the outputs
    are state). Input: the current the loop delivers over the next step (A) and the plant
    state; output: the force on each prismatic joint (to the plant's actuation), the current
    each motor gets and whether the limit clipped it.

    Timing: in the closed loop the discrete plant advances first, so the update at t_k reads
    the plant at t_(k+1) and the loop's current for step k+1, and its state is what the plant
    applies over step k+1: the forces of the plant's own state, as a Calc would give them,
    with one Python call a step. The initialization update computes step 0 from the current
    held in ``initial_currents`` state (``DriveSystems.set_initial_currents``; 0 A default).

    - Current limit: the loop's current is clipped to ± ``current_limit``; ``current_limited``
      is 1 on a leg while it is, 0 otherwise; ``current_limit_events`` turns its log into
      events.
    - Motor force: force_per_amp x the limited current, Kt 2π η / lead.
    - Coulomb friction, a discrete-time stick-slip model (time-stepping friction, as an
      implicit integrator resolves a friction cone on one degree of freedom): each step the
      friction is the force in [-F_c, F_c] nearest to the one that holds the leg,
      -(motor force + m ṙ/h + k (q - q_anchor)): it cancels the motor force, takes out the
      leg's velocity within the step and pulls the leg back to where it stuck (its anchor),
      until that needs more than F_c; then it slides with F_c against the motion (the sign
      of the force that would stop it this step). The anchor is discrete state: it stays
      while the leg is within F_c/k of it and follows the leg at that range beyond
      (a Jenkins element: presliding spring k with a slider of strength F_c). m is a lower
      bound of the leg's inertia (the reflected rotor plus the moving leg section), k =
      STICK_STIFFNESS m/h²; both terms are explicit in the plant's step, and stable for any
      leg inertia >= m (so for the platform's coupled legs too). At rest, a motor force
      below F_c does not move the leg at all; an external load L < F_c (gravity, the
      platform) moves it by L/k (presliding, at most F_c/k: 7 µm for the shipped preset) and
      it stays; above F_c it slides. With F_c = 0 there is no friction.
      The viscous friction is the joint's damping inside the plant (implicit, exact).

    Fixed numbers per leg (arrays of n); a drive with other numbers needs a new Diagram.

    .. pydrake_system::

        name: ElectricLegDrives
        input_ports:
        - leg_currents
        - plant_state
        output_ports:
        - applied_leg_forces
        - drive_currents
        - current_limited
    """

    def __init__(self, *, params: DriveParameters, state_size: int,
                 position_indices: np.ndarray | list[int],
                 velocity_indices: np.ndarray | list[int],
                 moving_masses: np.ndarray | list[float], time_step: float) -> None:
        super().__init__()
        if not (is_finite_number(time_step) and time_step > 0):
            raise ValueError(f"time_step = {shorten(time_step)}: must be a positive number")
        self.params = params
        self._position_index = np.asarray(position_indices, dtype=np.int64)
        self._velocity_index = np.asarray(velocity_indices, dtype=np.int64)
        n = self.num_legs = len(self._position_index)
        if len(self._velocity_index) != n or n == 0:
            raise ValueError(f"position_indices and velocity_indices must name the same "
                             f"legs, got {n} and {len(self._velocity_index)}")
        masses = np.asarray(moving_masses, dtype=float).reshape(-1)
        if masses.shape != (n,) or not np.all(np.isfinite(masses)) or np.any(masses < 0):
            raise ValueError(f"moving_masses must be {n} finite masses >= 0, got {masses}")
        h = float(time_step)
        self.stick_mass = params.reflected_inertia_kg + masses  # the leg's least inertia
        full = np.full(n, 1.0)
        self._force_per_amp = params.force_per_amp * full
        self._current_limit = params.current_limit * full
        self._coulomb = params.coulomb_friction * full
        self._stick_damping = self.stick_mass / h
        self.stick_stiffness = STICK_STIFFNESS * self.stick_mass / h ** 2
        self.presliding = self._coulomb / self.stick_stiffness  # m, F_c / k

        self.leg_currents_input = self.DeclareVectorInputPort("leg_currents", n)
        self.plant_state_input = self.DeclareVectorInputPort("plant_state", state_size)
        self._anchor = self.DeclareDiscreteState(n)
        self._initial_current = self.DeclareDiscreteState(n)
        self._forces = self.DeclareDiscreteState(n)
        self._currents = self.DeclareDiscreteState(n)
        self._limited = self.DeclareDiscreteState(n)
        self.applied_leg_forces_output = self.DeclareStateOutputPort(
            "applied_leg_forces", self._forces)
        self.drive_currents_output = self.DeclareStateOutputPort(
            "drive_currents", self._currents)
        self.current_limited_output = self.DeclareStateOutputPort(
            "current_limited", self._limited)
        self.DeclareInitializationDiscreteUpdateEvent(self._start)
        self.DeclarePeriodicDiscreteUpdateEvent(h, 0.0, self._step)

    def _run(self, context: Context, discrete_state: Any, current: np.ndarray,
             anchor: np.ndarray) -> None:
        x = self.plant_state_input.Eval(context)
        forces = discrete_state.get_mutable_value(self._forces)
        if not drive_step(current, x, anchor, self._position_index, self._velocity_index,
                          self._force_per_amp, self._current_limit, self._coulomb,
                          self._stick_damping, self.stick_stiffness, self.presliding, forces,
                          discrete_state.get_mutable_value(self._currents),
                          discrete_state.get_mutable_value(self._limited)):
            raise DivergenceError(
                f"ElectricLegDrives: the applied leg forces are not finite at t = "
                f"{context.get_time():.4f} s: {forces}", context.get_time(),
                "applied_leg_forces")

    def _start(self, context: Context, discrete_state: Any) -> None:
        # The legs stick where they start; step 0 takes the current held before t = 0.
        anchor = discrete_state.get_mutable_value(self._anchor)
        anchor[:] = self.plant_state_input.Eval(context)[self._position_index]
        self._run(context, discrete_state,
                  context.get_discrete_state(self._initial_current).get_value(), anchor)

    def _step(self, context: Context, discrete_state: Any) -> None:
        anchor = discrete_state.get_mutable_value(self._anchor)
        anchor[:] = context.get_discrete_state(self._anchor).get_value()
        self._run(context, discrete_state, self.leg_currents_input.Eval(context), anchor)

    def set_initial_currents(self, root_context: Context, currents: np.ndarray) -> None:
        """The current (A) over step 0 (see ``DriveSystems.set_initial_currents``)."""
        own = self.GetMyMutableContextFromRoot(root_context)
        own.SetDiscreteState(self._initial_current, currents)

    def anchors(self, root_context: Context) -> np.ndarray:
        """The stick anchors (m, joint positions) held in the Diagram's ``root_context``."""
        own = self.GetMyContextFromRoot(root_context)
        return own.get_discrete_state(self._anchor).get_value().copy()


# --- Wiring ----------------------------------------------------------------------------------

@dataclasses.dataclass
class DriveSystems:
    """The drive systems ``add_leg_drives`` added: ``leg_force_command`` is the input to connect
    the controller's (or the faults') leg forces to; the outputs are the drive system's."""

    params: DriveParameters
    force_to_current: Gain
    current_loop: LinearSystem
    drive: ElectricLegDrives

    @property
    def leg_force_command_input(self) -> InputPort:
        return self.force_to_current.get_input_port()

    @property
    def applied_leg_forces_output(self) -> OutputPort:
        return self.drive.applied_leg_forces_output

    @property
    def drive_currents_output(self) -> OutputPort:
        return self.drive.drive_currents_output

    @property
    def current_limited_output(self) -> OutputPort:
        return self.drive.current_limited_output

    def set_initial_currents(self, root_context: Context,
                             currents: np.ndarray | list[float]) -> None:
        """Sets the currents (A) of step 0 in ``root_context`` (default 0 A: the drives switch
        on at t = 0), e.g. the static-equilibrium forces / force_per_amp to start holding the
        platform: the loop's state (the current of the step under way) and the drive's
        initial current."""
        n = self.drive.num_legs
        currents = np.asarray(currents, dtype=float)
        if currents.shape != (n,) or not np.all(np.isfinite(currents)):
            raise ValueError(f"currents must be {n} finite numbers, got {shorten(currents)}")
        self.current_loop.GetMyMutableContextFromRoot(root_context).SetDiscreteState(currents)
        self.drive.set_initial_currents(root_context, currents)


def add_leg_drives(builder: DiagramBuilder, plant: MultibodyPlant,
                   joints: list[PrismaticJoint], params: DriveParameters, *,
                   time_step: float, moving_masses: np.ndarray | list[float]
                   ) -> DriveSystems:
    """Adds electric drives for ``joints`` (prismatic, actuated, the plant's actuators in this
    order: the plant's actuation input takes one force per joint) between a
    ``leg_force_command`` and the plant: Gain 1/force_per_amp, the current loop, and
    ``ElectricLegDrives`` into the plant's actuation port. ``moving_masses`` (kg, one per
    joint) is the mass each joint moves at least (its child body), for the stick model.

    The current loop is a discrete LinearSystem at ``time_step`` whose state is the current
    of the step under way, i, and whose output is the next step's, a i + (1 - a) i_cmd, with
    the pole a = exp(-2π f_c h): the first-order lag sampled exactly (i(t_k) = I (1 - a^k)
    after a step of the command to I at t = 0 from 0 A). In the closed loop the discrete
    plant advances first, so the updates at t_k see the command of t_(k+1): the drive's
    update takes that output as the current of step k+1, and the loop adds no delay of its
    own (f_c -> ∞ gives the command itself, the ideal source)."""
    n = len(joints)
    actuators = joint_actuators(plant, joints)
    order = [int(a.index()) for a in actuators]
    if plant.num_actuated_dofs() != n or order != sorted(order):
        raise ValueError("the drives need every actuator of the plant, one per joint, in the "
                         "plant's actuator order")
    h = float(time_step)
    if plant.time_step() != h:
        raise ValueError(f"time_step = {shorten(time_step)}: the drives step with the discrete "
                         f"plant, whose time step is {plant.time_step()}")
    nq = plant.num_positions()
    drive = builder.AddNamedSystem("electric_leg_drives", ElectricLegDrives(
        params=params, state_size=plant.num_multibody_states(),
        position_indices=[j.position_start() for j in joints],
        velocity_indices=[nq + j.velocity_start() for j in joints],
        moving_masses=moving_masses, time_step=h))
    gain = builder.AddNamedSystem("drive_force_to_current",
                                  Gain(1.0 / params.force_per_amp, n))
    a = params.current_loop_pole(h)
    eye = np.eye(n)
    loop = builder.AddNamedSystem("drive_current_loop", LinearSystem(
        A=a * eye, B=(1.0 - a) * eye, C=a * eye, D=(1.0 - a) * eye, time_period=h))
    builder.Connect(gain.get_output_port(), loop.get_input_port())
    builder.Connect(loop.get_output_port(), drive.leg_currents_input)
    builder.Connect(plant.get_state_output_port(), drive.plant_state_input)
    builder.Connect(drive.applied_leg_forces_output, plant.get_actuation_input_port())
    return DriveSystems(params=params, force_to_current=gain, current_loop=loop, drive=drive)


# --- The kind: drives: {kind: electric, ...} ------------------------------------------------

def current_limit_events(time: np.ndarray, current_limited: np.ndarray,
                         commanded_forces: np.ndarray,
                         params: DriveParameters) -> list[dict[str, float]]:
    """The current-limit events of a run, per leg that hit it: leg (1-n), first time (s),
    total time (s) and the worst commanded current (A, |leg force command| / force_per_amp),
    from the logs of ``current_limited`` and of the leg force command (like
    ``gsp_drake.metrics.limit_events``' "force_clamped")."""
    time = np.asarray(time, dtype=float)
    limited = np.asarray(current_limited, dtype=float) > 0.5
    commanded = np.abs(np.asarray(commanded_forces, dtype=float)) / params.force_per_amp
    if limited.shape != commanded.shape or limited.shape[0] != time.shape[0]:
        raise ValueError(f"time {time.shape}, current_limited {limited.shape} and "
                         f"commanded_forces {commanded.shape} must have one row per step")
    step = float(np.median(np.diff(time))) if len(time) > 1 else 0.0
    events = []
    for leg in range(limited.shape[1]):
        hit = limited[:, leg]
        if hit.any():
            events.append({"leg": leg + 1, "first_time_s": float(time[hit][0]),
                           "total_time_s": float(hit.sum() * step),
                           "worst_commanded_A": float(commanded[hit, leg].max())})
    return events


@dataclasses.dataclass(frozen=True)
class ElectricDrive:
    """``drives: {kind: electric, preset: NAME, <numbers>}``: a brushless motor on a ball screw
    per leg, of the numbers ``params``. It adds the drives' systems between the station's leg
    forces and the plant (``add_leg_drives``), sets their plant part in a Context (reflected
    inertia, viscous friction), adds the reflected inertia to what the station's hold is
    shaped by, and reports a run's current-limit events."""

    kind: ClassVar[str] = "electric"
    config_fields: ClassVar[tuple[str, ...]] = ("preset", *DRIVE_NUMBERS)
    logged_ports: ClassVar[tuple[str, ...]] = ("drive_currents", "status")
    params: DriveParameters

    @classmethod
    def check_config(cls, config: DriveSection) -> None:
        """ValueError naming the field: an unknown preset, a number out of its range."""
        if config.preset is not None:
            if not isinstance(config.preset, str) or config.preset not in drive_preset_names():
                raise ValueError(f"drives.preset = {shorten(config.preset)}: unknown preset; "
                                 f"the presets are {drive_preset_names()}")
        for field in DRIVE_NUMBERS:
            value = getattr(config, field)
            if value is not None:
                check_drive_number(field, value)

    @classmethod
    def from_config(cls, config: DriveSection) -> ElectricDrive:
        """The drive of a checked ``drives:`` section: the preset's numbers
        (``DEFAULT_DRIVE_PRESET`` when none is named) with the numbers given in their
        place."""
        name = config.preset or DEFAULT_DRIVE_PRESET
        preset = load_drive_preset(name)["parameters"]
        numbers_ = {field: float(preset[field]["value"] if getattr(config, field) is None
                                 else getattr(config, field)) for field in DRIVE_NUMBERS}
        return cls(DriveParameters(preset=name, **numbers_))

    def add(self, builder: DiagramBuilder, gsp: GspPlant, *, time_step: float
            ) -> DriveSystems:
        """The platform's six drives in ``builder`` (``add_leg_drives`` on its prismatic
        joints; the moving mass of a leg is its upper section), connected to the plant's
        actuation."""
        return add_leg_drives(builder, gsp.plant, gsp.prismatic, self.params,
                              time_step=time_step,
                              moving_masses=[b.default_mass() for b in gsp.upper])

    def apply(self, gsp: GspPlant, plant_context: Context) -> None:
        """The drives' plant part in ``plant_context`` (``apply_leg_drive_parameters``)."""
        apply_leg_drive_parameters(gsp.plant, gsp.prismatic, plant_context, self.params)

    def hold_inertia(self, inertia: np.ndarray) -> np.ndarray:
        """The leg-space ``inertia`` plus the reflected inertia on each leg: what a drive's
        position loop is tuned to at commissioning."""
        return inertia + self.params.reflected_inertia_kg * np.eye(len(inertia))

    def events(self, signals: dict[str, np.ndarray]) -> dict[str, list[dict[str, float]]]:
        """A run's current-limit events from its signals (``status``: the six loop gaps, then
        the six current-limited flags; ``leg_forces``: the commanded forces)."""
        return {"current_limited": current_limit_events(
            signals["time"], signals["status"][:, 6:], signals["leg_forces"], self.params)}
