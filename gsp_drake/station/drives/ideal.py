"""Ideal leg drives, ``drives: {kind: ideal}`` (the default, the paper's): each leg is a force
source, so the station's leg forces go straight into the plant's actuation and nothing is
added; the plant keeps its model file's actuator and joint values (no rotor inertia, gear
ratio 1, no damping for the shipped platform)."""

from __future__ import annotations

import dataclasses
from typing import ClassVar

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import PrismaticJoint
from pydrake.systems.framework import Context, DiagramBuilder, InputPort, OutputPort
from pydrake.systems.primitives import ConstantVectorSource

from gsp_drake.model.plant import GspPlant
from gsp_drake.station.drives.base import DriveSection, joint_actuators


def restore_leg_drive_defaults(plant: MultibodyPlant, joints: list[PrismaticJoint],
                               plant_context: Context) -> None:
    """Sets, in ``plant_context``, each joint's actuator rotor inertia and gear ratio and the
    joint's damping to the plant's defaults (the model file's values): the legs without a
    drive's plant part."""
    for joint, actuator in zip(joints, joint_actuators(plant, joints)):
        actuator.SetRotorInertia(plant_context, actuator.default_rotor_inertia())
        actuator.SetGearRatio(plant_context, actuator.default_gear_ratio())
        joint.SetDamping(plant_context, joint.default_damping())


@dataclasses.dataclass
class ForceSources:
    """The ports of ideal drives in the station: the leg forces go into the plant's actuation
    as they come (``applied_leg_forces_output`` None: what comes in is applied); no current
    flows and none is limited (zeros)."""

    leg_force_command_input: InputPort
    drive_currents_output: OutputPort
    current_limited_output: OutputPort
    applied_leg_forces_output: OutputPort | None = None


@dataclasses.dataclass(frozen=True)
class IdealDrive:
    """``drives: {kind: ideal}``: force sources. It takes no field of ``drives:`` but its
    kind; it adds no system (zeros for the currents the station reports), sets nothing of
    the plant but its defaults, adds nothing to the hold's inertia and has no events."""

    kind: ClassVar[str] = "ideal"
    config_fields: ClassVar[tuple[str, ...]] = ()  # the fields of ``drives:`` it takes
    logged_ports: ClassVar[tuple[str, ...]] = ()  # the station's ports a run logs for it

    @classmethod
    def check_config(cls, config: DriveSection) -> None:
        """Nothing to check beyond ``DriveConfig.validate`` (no numbers)."""

    @classmethod
    def from_config(cls, config: DriveSection) -> IdealDrive:
        """The ideal drive of a checked ``drives:`` section."""
        return cls()

    def add(self, builder: DiagramBuilder, gsp: GspPlant, *, time_step: float
            ) -> ForceSources:
        """The station's drive ports for ``gsp`` in ``builder``: its actuation input, and
        zero currents (one ``ConstantVectorSource``)."""
        zeros = builder.AddNamedSystem("ideal_drives", ConstantVectorSource(np.zeros(6)))
        return ForceSources(leg_force_command_input=gsp.plant.get_actuation_input_port(),
                            drive_currents_output=zeros.get_output_port(),
                            current_limited_output=zeros.get_output_port())

    def apply(self, gsp: GspPlant, plant_context: Context) -> None:
        """The plant's defaults in ``plant_context`` (``restore_leg_drive_defaults``)."""
        restore_leg_drive_defaults(gsp.plant, gsp.prismatic, plant_context)

    def hold_inertia(self, inertia: np.ndarray) -> np.ndarray:
        """The leg-space inertia the station's hold is shaped by: the platform's alone."""
        return inertia

    def events(self, signals: dict[str, np.ndarray]) -> dict[str, list[dict[str, float]]]:
        """A run's drive events: none."""
        return {}
