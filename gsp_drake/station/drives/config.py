"""The legs' drives as a scenario gives them, ``drives:``: ``{kind: ideal}`` (the default: a
force source, today's legs) or ``{kind: electric, preset: NAME, ...}`` (``presets/NAME.yaml``,
each number cited there; any number given overrides the preset's), and the kinds they resolve
to, one dataclass each (Drake's hardware_sim ``model_drivers``, dispatched by type): each adds
itself to the station's builder, applies its plant part to a Context, gives the inertia the
station's hold is shaped by and reports a run's events.

A new kind of drive is a module of its own (its class, with the methods of ``IdealDrive``,
and its systems) and three lines here: its fields in ``DriveConfig``, its entry in
``DRIVE_KINDS`` and in ``Drive``."""

import dataclasses

from gsp_drake.errors import shorten
from gsp_drake.station.drives.base import DrivePorts
from gsp_drake.station.drives.electric import ElectricDrive
from gsp_drake.station.drives.ideal import IdealDrive
from gsp_drake.station.drives.parameters import (
    DEFAULT_DRIVE_PRESET,
    DRIVE_NUMBERS,
    DriveParameters,
    drive_preset_names,
    load_drive_preset,
)

__all__ = ["DEFAULT_DRIVE_PRESET", "DRIVE_KINDS", "DRIVE_NUMBERS", "Drive", "DriveConfig",
           "DriveParameters", "DrivePorts", "ElectricDrive", "IdealDrive", "drive_preset_names",
           "load_drive_preset", "resolve_drives"]

Drive = IdealDrive | ElectricDrive
"""A resolved ``drives:`` section: one dataclass per kind."""
DRIVE_KINDS: dict[str, type[IdealDrive] | type[ElectricDrive]] = {
    "ideal": IdealDrive, "electric": ElectricDrive}
"""The kinds by the name ``drives.kind`` gives."""


@dataclasses.dataclass
class DriveConfig:
    """``drives:`` of a scenario. ``kind``: "ideal" (the legs are force sources, the default)
    or "electric". An electric drive takes the numbers of ``preset`` (a file of
    gsp_drake/station/drives/presets/; None: ``DEFAULT_DRIVE_PRESET``); each number given
    here replaces the preset's:

    - ``rotor_inertia`` J (kg m²), ``screw_lead`` (m/rev), ``efficiency`` η in (0, 1];
    - ``viscous_friction`` (N s/m, the prismatic joint's damping), ``coulomb_friction`` (N);
    - ``torque_constant`` Kt (N m/A), ``current_limit`` (A), ``current_loop_bandwidth`` (Hz).

    The section stays flat (one mapping, a ``kind`` and the numbers) so that scenario files and
    a sweep's dotted keys (``drives.kind``, ``drives.current_limit``) read it as they always
    have; ``resolve`` gives the kind's own dataclass.
    """

    kind: str = "ideal"
    preset: str | None = None
    rotor_inertia: float | None = None
    screw_lead: float | None = None
    efficiency: float | None = None
    viscous_friction: float | None = None
    coulomb_friction: float | None = None
    torque_constant: float | None = None
    current_limit: float | None = None
    current_loop_bandwidth: float | None = None

    def validate(self) -> "DriveConfig":
        """ValueError naming the field and its value: an unknown kind, a field the kind does
        not take (a preset or numbers given to an ideal drive), and the kind's own checks (an
        unknown preset, a non-positive lead, J, Kt, current limit or bandwidth, an efficiency
        outside (0, 1], a negative friction)."""
        if not isinstance(self.kind, str) or self.kind not in DRIVE_KINDS:
            raise ValueError(f"drives.kind = {shorten(self.kind)}: must be one of "
                             f"{list(DRIVE_KINDS)}")
        kind = DRIVE_KINDS[self.kind]
        for field in dataclasses.fields(self)[1:]:  # every field but the kind
            value = getattr(self, field.name)
            if value is None or field.name in kind.config_fields:
                continue
            takers = " or ".join(repr(name) for name, other in DRIVE_KINDS.items()
                                 if field.name in other.config_fields)
            what = "a preset" if field.name == "preset" else "drive numbers"
            raise ValueError(f"drives.{field.name} = {shorten(value)}: only kind {takers} "
                             f"takes {what} (kind is {self.kind!r})")
        kind.check_config(self)
        return self

    def resolve(self) -> Drive:
        """The drive of this section, checked (``validate``): an ``IdealDrive`` or an
        ``ElectricDrive`` (its preset's numbers with those given here in their place)."""
        return DRIVE_KINDS[self.validate().kind].from_config(self)


def resolve_drives(config: DriveConfig) -> Drive:
    """``config.resolve()``; ValueError for anything but a ``DriveConfig``."""
    if not isinstance(config, DriveConfig):
        raise ValueError(f"drives must be a DriveConfig, got {shorten(config)}")
    return config.resolve()
