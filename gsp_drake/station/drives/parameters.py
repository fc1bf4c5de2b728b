"""The numbers of an electric leg drive (``DriveParameters``, SI units, the same for the six
legs), their checks and the shipped presets they start from (``presets/NAME.yaml``, each number
cited there). The drive's model is ``gsp_drake.station.drives.electric``."""

import dataclasses
import math
from importlib.resources import as_file, files
from pathlib import Path
from typing import Any, NoReturn

from gsp_drake import files as gsp_files
from gsp_drake.checks import check_number
from gsp_drake.errors import shorten

DEFAULT_DRIVE_PRESET = "linearmech_sa0_bs1"
# The numbers of a drive, in the order the presets and the messages list them.
DRIVE_NUMBERS = ("rotor_inertia", "screw_lead", "efficiency", "viscous_friction",
                 "coulomb_friction", "torque_constant", "current_limit",
                 "current_loop_bandwidth")
# Each number's range: (low, high, low_open): > 0, >= 0, or the efficiency's (0, 1].
_RANGES = {**{field: (0.0, math.inf, True) for field in (
               "rotor_inertia", "screw_lead", "torque_constant", "current_limit",
               "current_loop_bandwidth")},
           **{field: (0.0, math.inf, False) for field in ("viscous_friction",
                                                           "coulomb_friction")},
           "efficiency": (0.0, 1.0, True)}
# The stick model's presliding spring, k = STICK_STIFFNESS m / h², and its damping, m / h (the
# velocity a step of the leg's least inertia m removes): both explicit in the step, stable
# for any leg whose inertia is >= m (see ElectricLegDrives).
STICK_STIFFNESS = 0.25


def check_drive_number(field: str, value: object) -> None:
    """ValueError naming ``drives.field`` for a value that is not a finite number in its range
    (``_RANGES``)."""
    low, high, low_open = _RANGES[field]
    check_number(f"drives.{field}", value, low=low, high=high, low_open=low_open, show=shorten)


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

    def __post_init__(self) -> None:
        for field in DRIVE_NUMBERS:
            check_drive_number(field, getattr(self, field))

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


def load_drive_preset(name: str) -> dict[str, Any]:
    """The data of preset ``name``: ``sources`` and ``parameters`` (each number with
    ``value``, ``unit``, ``source``, ``note``), checked: every number of a drive is there, in
    range, and cites a source that has an address. ValueError naming the preset and the
    field otherwise."""
    if name not in drive_preset_names():
        raise ValueError(f"drives.preset = {shorten(name)}: unknown preset; the presets are "
                         f"{drive_preset_names()}")
    path = _preset_dir() / f"{name}.yaml"
    data, _ = gsp_files.read_yaml(path, "drive preset")

    def bad(where: str, why: str) -> NoReturn:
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
            check_drive_number(field, entry["value"])
        except ValueError as error:
            bad(f"parameters.{field}.value", str(error))
    return data
