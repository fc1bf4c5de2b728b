"""The external wrench's section of a scenario (``disturbance:``), which checks itself; the
source system that applies it is ``gsp_drake.station.disturbance``."""

import dataclasses

import numpy as np

from gsp_drake.checks import is_finite_number


@dataclasses.dataclass
class DisturbanceConfig:
    """External force (N) and torque (N m) on the platform, world frame, at its origin;
    optionally switching to ``step_force``/``step_torque`` at ``step_time`` (s)."""

    force: list[float] = dataclasses.field(default_factory=lambda: [0.0, 0.0, 0.0])
    torque: list[float] = dataclasses.field(default_factory=lambda: [0.0, 0.0, 0.0])
    step_time: float | None = None
    step_force: list[float] | None = None
    step_torque: list[float] | None = None

    def validate(self, *, duration: float | None = None) -> "DisturbanceConfig":
        """ValueError naming the field and its value for a disturbance a run cannot use:
        ``force``, ``torque`` and, when given, ``step_force`` and ``step_torque`` are 3 finite
        numbers each; a ``step_time`` is a finite number in [0, ``duration``] (>= 0 when the
        duration is not known) and comes with both step values.

        Returns:
            This section (checked).
        """
        for field in ("force", "torque", "step_force", "step_torque"):
            value = getattr(self, field)
            if value is None and field.startswith("step_"):
                continue
            try:
                good = len(value) == 3 and all(is_finite_number(v) for v in value)
            except TypeError:  # no length: a number, None
                good = False
            if not good:
                shown = value.tolist() if isinstance(value, np.ndarray) else value
                raise ValueError(f"disturbance.{field} = {shown!r}: must be 3 finite numbers")
        when = self.step_time
        if when is None:
            return self
        if not is_finite_number(when):
            raise ValueError(f"disturbance.step_time = {when!r}: must be a finite number")
        if duration is not None and not 0 <= when <= duration:
            raise ValueError(f"disturbance.step_time = {when!r}: must be in [0, {duration:g}]")
        if when < 0:
            raise ValueError(f"disturbance.step_time = {when!r}: must be >= 0")
        if self.step_force is None or self.step_torque is None:
            raise ValueError(f"disturbance.step_time = {when!r}: needs step_force and "
                             "step_torque")
        return self


def check_disturbance(config: DisturbanceConfig, duration: float | None = None) -> None:
    """``config.validate(duration=duration)``, the one check of ``ScenarioConfig.validate``
    and ``PlatformDisturbance`` (``set_config``); ValueError for anything but a
    ``DisturbanceConfig``."""
    if not isinstance(config, DisturbanceConfig):
        raise ValueError(f"disturbance must be a DisturbanceConfig, got {config!r}")
    config.validate(duration=duration)
