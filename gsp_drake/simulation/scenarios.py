"""Scenario configs (the paper's Cases 1-3, Sec. 4) as typed dataclasses loaded from YAML with
``pydrake.common.yaml.yaml_load_typed``. The shipped files live in
gsp_drake/simulation/scenarios/."""

import dataclasses
from pathlib import Path

import numpy as np
from pydrake.common.yaml import yaml_load_typed

from gsp_drake.kinematics.trajectories import TrajectoryConfig
from gsp_drake.resources import scenario_dir


@dataclasses.dataclass
class DisturbanceConfig:
    """External force (N) and torque (N m) on the platform, world frame, at its origin;
    optionally switching to ``step_force``/``step_torque`` at ``step_time`` (s)."""

    force: list[float] = dataclasses.field(default_factory=lambda: [0.0, 0.0, 0.0])
    torque: list[float] = dataclasses.field(default_factory=lambda: [0.0, 0.0, 0.0])
    step_time: float | None = None
    step_force: list[float] | None = None
    step_torque: list[float] | None = None


@dataclasses.dataclass
class UncertaintyConfig:
    """How the simulated plant differs from the controllers' nominal model: every body's
    mass and rotational inertia (platform and leg sections) is ``mass_scale`` times nominal."""

    mass_scale: float = 1.2


@dataclasses.dataclass
class ScenarioConfig:
    description: str = ""
    duration: float = 2.0
    time_step: float = 1e-3
    fk_mode: str = "warm"
    trajectory: TrajectoryConfig = dataclasses.field(default_factory=TrajectoryConfig)
    disturbance: DisturbanceConfig = dataclasses.field(default_factory=DisturbanceConfig)
    uncertainty: UncertaintyConfig = dataclasses.field(default_factory=UncertaintyConfig)
    name: str = ""

    def validate(self):
        if not (np.isfinite(self.duration) and self.duration > 0):
            raise ValueError(f"scenario {self.name}: duration must be positive, got "
                             f"{self.duration}")
        if not (np.isfinite(self.time_step) and 0 < self.time_step <= self.duration):
            raise ValueError(f"scenario {self.name}: time_step must be in (0, duration], got "
                             f"{self.time_step}")
        if self.fk_mode not in ("svr", "warm"):
            raise ValueError(f"scenario {self.name}: fk_mode must be 'svr' or 'warm', got "
                             f"{self.fk_mode!r}")
        if not (np.isfinite(self.uncertainty.mass_scale) and self.uncertainty.mass_scale > 0):
            raise ValueError(f"scenario {self.name}: uncertainty.mass_scale must be positive")
        d = self.disturbance
        for name in ("force", "torque", "step_force", "step_torque"):
            value = getattr(d, name)
            if value is None:
                continue
            if len(value) != 3 or not np.all(np.isfinite(value)):
                raise ValueError(f"scenario {self.name}: disturbance.{name} must be 3 finite "
                                 f"numbers, got {value}")
        if d.step_time is not None and (d.step_force is None or d.step_torque is None):
            raise ValueError(f"scenario {self.name}: a disturbance step_time needs step_force "
                             "and step_torque")
        try:
            self.trajectory.validate()
        except ValueError as error:
            raise ValueError(f"scenario {self.name}: {error}") from None
        return self


def scenario_names():
    return sorted(p.stem for p in scenario_dir().glob("*.yaml"))


def load_scenario(name_or_path):
    """A scenario by name (gsp_drake/scenarios/NAME.yaml) or from a YAML path."""
    path = Path(name_or_path)
    if path.suffix not in (".yaml", ".yml"):
        if name_or_path not in scenario_names():
            raise ValueError(f"unknown scenario {name_or_path!r}: choose one of "
                             f"{scenario_names()} or give a YAML file")
        path = scenario_dir() / f"{name_or_path}.yaml"
    if not path.exists():
        raise ValueError(f"no scenario file {path}")
    try:
        config = yaml_load_typed(schema=ScenarioConfig, filename=str(path))
    except RuntimeError as error:
        raise ValueError(f"malformed scenario file {path}: {error}") from None
    config.name = config.name or path.stem
    return config.validate()
