"""What every kind of leg drive shares: what it reads of the ``drives:`` section
(``DriveSection``), the ports it gives the station (``DrivePorts``) and the actuators of the
plant's legs (``joint_actuators``). The kinds are ``ideal.IdealDrive`` and
``electric.ElectricDrive``; ``config`` holds the section and the registry of kinds."""

from typing import Protocol

from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import JointActuator, PrismaticJoint
from pydrake.systems.framework import InputPort, OutputPort


class DriveSection(Protocol):
    """What a kind reads of the ``drives:`` section (``config.DriveConfig``): its kind and
    preset by name, and its own numbers (``getattr``, by the names in its
    ``config_fields``)."""

    kind: str
    preset: str | None


class DrivePorts(Protocol):
    """The ports a kind's ``add`` gives the station: where the leg forces go in, the forces
    the plant gets (None: those that go in), the motor currents (A) and the current-limited
    flags (1 while a leg's current is clipped)."""

    @property
    def leg_force_command_input(self) -> InputPort: ...

    @property
    def applied_leg_forces_output(self) -> OutputPort | None: ...

    @property
    def drive_currents_output(self) -> OutputPort: ...

    @property
    def current_limited_output(self) -> OutputPort: ...


def joint_actuators(plant: MultibodyPlant, joints: list[PrismaticJoint]) -> list[JointActuator]:
    """The actuator of each of ``joints`` (ValueError naming the joints that have none)."""
    by_joint = {}
    for index in plant.GetJointActuatorIndices():
        actuator = plant.get_joint_actuator(index)
        by_joint[int(actuator.joint().index())] = actuator
    missing = [j.name() for j in joints if int(j.index()) not in by_joint]
    if missing:
        raise ValueError(f"joints {missing} have no actuator: a drive needs one")
    return [by_joint[int(j.index())] for j in joints]
