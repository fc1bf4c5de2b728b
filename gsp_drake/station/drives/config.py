"""The legs' drives as a scenario gives them: ``drives: {kind: ideal}`` (the default: a force
source, today's legs) or ``{kind: electric, preset: NAME, ...}`` (``presets/NAME.yaml``, each
number cited there; any number given overrides the preset's), and the numbers they resolve to
(``DriveParameters``). The electric model itself is ``gsp_drake.station.drives.electric``."""

import dataclasses
import math
import numbers
from importlib.resources import as_file, files
from pathlib import Path

import numpy as np

from gsp_drake import files as gsp_files
from gsp_drake.errors import shorten

__all__ = ["DEFAULT_DRIVE_PRESET", "DRIVE_KINDS", "DriveConfig", "DriveParameters",
           "drive_preset_names", "load_drive_preset", "resolve_drives"]

DRIVE_KINDS = ("ideal", "electric")
DEFAULT_DRIVE_PRESET = "linearmech_sa0_bs1"
# The numbers of a drive, in the order the presets and the messages list them.
DRIVE_NUMBERS = ("rotor_inertia", "screw_lead", "efficiency", "viscous_friction",
                 "coulomb_friction", "torque_constant", "current_limit",
                 "current_loop_bandwidth")
_POSITIVE = ("rotor_inertia", "screw_lead", "torque_constant", "current_limit",
             "current_loop_bandwidth")
_NONNEGATIVE = ("viscous_friction", "coulomb_friction")
# The stick model's presliding spring, k = STICK_STIFFNESS m / h², and its damping, m / h (the
# velocity a step of the leg's least inertia m removes): both explicit in the step, stable
# for any leg whose inertia is >= m (see ElectricLegDrives).
STICK_STIFFNESS = 0.25


def _check_number(field: str, value, *, positive=False, nonnegative=False, unit_interval=False):
    """ValueError naming ``drives.field`` for a value that is not a finite number in range."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real) or \
            not math.isfinite(value):
        raise ValueError(f"drives.{field} = {shorten(value)}: must be a finite number")
    if positive and not value > 0:
        raise ValueError(f"drives.{field} = {value!r}: must be > 0")
    if nonnegative and not value >= 0:
        raise ValueError(f"drives.{field} = {value!r}: must be >= 0")
    if unit_interval and not 0 < value <= 1:
        raise ValueError(f"drives.{field} = {value!r}: must be in (0, 1]")


def _check_drive_number(field: str, value):
    _check_number(field, value, positive=field in _POSITIVE,
                  nonnegative=field in _NONNEGATIVE, unit_interval=field == "efficiency")


@dataclasses.dataclass
class DriveConfig:
    """``drives:`` of a scenario. ``kind``: "ideal" (the legs are force sources, the default)
    or "electric". An electric drive takes the numbers of ``preset`` (a file of
    gsp_drake/station/drives/presets/; None: ``DEFAULT_DRIVE_PRESET``); each number given
    here replaces the preset's:

    - ``rotor_inertia`` J (kg m²), ``screw_lead`` (m/rev), ``efficiency`` η in (0, 1];
    - ``viscous_friction`` (N s/m, the prismatic joint's damping), ``coulomb_friction`` (N);
    - ``torque_constant`` Kt (N m/A), ``current_limit`` (A), ``current_loop_bandwidth`` (Hz).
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
        """ValueError naming the field and its value: an unknown kind or preset, numbers or a
        preset given to an ideal drive, a non-positive lead, J, Kt, current limit or
        bandwidth, an efficiency outside (0, 1], a negative friction."""
        if self.kind not in DRIVE_KINDS:
            raise ValueError(f"drives.kind = {shorten(self.kind)}: must be one of "
                             f"{list(DRIVE_KINDS)}")
        given = [f for f in DRIVE_NUMBERS if getattr(self, f) is not None]
        if self.kind == "ideal":
            if self.preset is not None:
                raise ValueError(f"drives.preset = {shorten(self.preset)}: only kind "
                                 "'electric' takes a preset (kind is 'ideal')")
            if given:
                raise ValueError(f"drives.{given[0]} = {getattr(self, given[0])!r}: only "
                                 "kind 'electric' takes drive numbers (kind is 'ideal')")
            return self
        if self.preset is not None:
            if not isinstance(self.preset, str) or self.preset not in drive_preset_names():
                raise ValueError(f"drives.preset = {shorten(self.preset)}: unknown preset; "
                                 f"the presets are {drive_preset_names()}")
        for field in given:
            _check_drive_number(field, getattr(self, field))
        return self


@dataclasses.dataclass(frozen=True)
class DriveParameters:
    """The resolved numbers of an electric drive (the same for the six legs), SI units, and
    the figures derived from them. ``preset`` names the file they started from."""

    preset: str | None
    rotor_inertia: float
    screw_lead: float
    efficiency: float
    viscous_friction: float
    coulomb_friction: float
    torque_constant: float
    current_limit: float
    current_loop_bandwidth: float

    def __post_init__(self):
        for field in DRIVE_NUMBERS:
            _check_drive_number(field, getattr(self, field))

    @property
    def gear_ratio(self) -> float:
        """Motor rad per m of rod travel, 2π/lead: the prismatic actuator's gear ratio."""
        return 2.0 * math.pi / self.screw_lead

    @property
    def reflected_inertia_kg(self) -> float:
        """J (2π/lead)² / η (kg): the rotor's inertia as mass on the leg."""
        return self.rotor_inertia * self.gear_ratio ** 2 / self.efficiency

    @property
    def force_per_amp(self) -> float:
        """Kt 2π η / lead (N/A): rod force per motor current."""
        return self.torque_constant * self.gear_ratio * self.efficiency

    @property
    def max_force(self) -> float:
        """force_per_amp x current_limit (N): the most a leg's motor pushes."""
        return self.force_per_amp * self.current_limit

    @property
    def current_time_constant(self) -> float:
        """1 / (2π f_c) (s): the current loop's time constant."""
        return 1.0 / (2.0 * math.pi * self.current_loop_bandwidth)

    def current_loop_pole(self, time_step: float) -> float:
        """exp(-2π f_c h): the discrete current loop's pole at the step ``time_step``."""
        return math.exp(-time_step / self.current_time_constant)

    def nominal_terms(self) -> dict[str, float]:
        """What a leg force costs through the drive, for a controller that models it:
        f_motor = reflected_inertia_kg r̈ + viscous_friction ṙ + coulomb_friction sign(ṙ) on
        top of the ideal leg's force."""
        return {"reflected_inertia_kg": self.reflected_inertia_kg,
                "viscous_friction": self.viscous_friction,
                "coulomb_friction": self.coulomb_friction}


def _preset_dir() -> Path:
    with as_file(files("gsp_drake.station.drives").joinpath("presets")) as path:
        return Path(path)


def drive_preset_names() -> list[str]:
    """The shipped presets (gsp_drake/station/drives/presets/NAME.yaml)."""
    return sorted(p.stem for p in _preset_dir().glob("*.yaml"))


def load_drive_preset(name: str) -> dict:
    """The data of preset ``name``: ``sources`` and ``parameters`` (each number with
    ``value``, ``unit``, ``source``, ``note``), checked: every number of a drive is there, in
    range, and cites a source that has an address. ValueError naming the preset and the
    field otherwise."""
    if name not in drive_preset_names():
        raise ValueError(f"drives.preset = {shorten(name)}: unknown preset; the presets are "
                         f"{drive_preset_names()}")
    path = _preset_dir() / f"{name}.yaml"
    data, _ = gsp_files.read_yaml(path, "drive preset")

    def bad(where, why):
        raise ValueError(f"drive preset {path}: {where}: {why}")

    if not isinstance(data, dict):
        bad("the file", "must be a mapping")
    sources, parameters = data.get("sources"), data.get("parameters")
    if not isinstance(sources, dict) or not isinstance(parameters, dict):
        bad("the file", "needs the mappings 'sources' and 'parameters'")
    for key, source in sources.items():
        if not isinstance(source, dict) or not source.get("title") or not source.get("url"):
            bad(f"sources.{key}", "needs a title and a url")
    unknown = sorted(set(parameters) - set(DRIVE_NUMBERS))
    if unknown:
        bad(f"parameters.{unknown[0]}", f"not a drive number (they are {list(DRIVE_NUMBERS)})")
    for field in DRIVE_NUMBERS:
        entry = parameters.get(field)
        if not isinstance(entry, dict) or "value" not in entry:
            bad(f"parameters.{field}", "missing (each number needs value, unit, source)")
        if entry.get("source") not in sources:
            bad(f"parameters.{field}.source", f"{shorten(entry.get('source'))} is not one of "
                f"the sources {sorted(sources)}")
        try:
            _check_drive_number(field, entry["value"])
        except ValueError as error:
            bad(f"parameters.{field}.value", str(error))
    return data


def resolve_drives(config: DriveConfig) -> DriveParameters | None:
    """The numbers of ``config``'s drive: None for an ideal drive; else the preset's
    (``DEFAULT_DRIVE_PRESET`` when none is named) with the numbers ``config`` gives in their
    place. ValueError naming the field for a bad config."""
    if not isinstance(config, DriveConfig):
        raise ValueError(f"drives must be a DriveConfig, got {shorten(config)}")
    config.validate()
    if config.kind == "ideal":
        return None
    name = config.preset or DEFAULT_DRIVE_PRESET
    preset = load_drive_preset(name)["parameters"]
    numbers_ = {field: float(preset[field]["value"] if getattr(config, field) is None
                             else getattr(config, field)) for field in DRIVE_NUMBERS}
    return DriveParameters(preset=name, **numbers_)


