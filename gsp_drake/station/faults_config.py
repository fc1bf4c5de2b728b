"""The faults' section of a scenario (``faults:``, flat: one field or two per fault, so that
scenario files and a sweep's dotted keys read it as they always have) and the kinds of fault
it switches on, one dataclass each (``FAULT_KINDS``), each owning its fields, its checks and
its part of the station:

- a sensor fault's ``measure`` runs, in ``FAULT_KINDS``' order, inside the one discrete-time
  system of the sensor faults (``station.faults.LegSensorFaults``); the noise's part is also
  its ``RandomSource``, the delay's the depth of the measurement buffer;
- an actuation fault adds its own system between the command and the drives (``add``), in
  ``FAULT_KINDS``' order.

A new kind of fault is its fields in ``FaultsConfig``, its class (``fields``, ``check``,
``active``, ``from_config`` and ``measure`` or ``add``) and its entry in ``FAULT_KINDS``, all
here (and its system in ``station.faults`` if a Drake primitive does not do)."""

import dataclasses
import math
import typing
from typing import ClassVar

import numpy as np
from pydrake.common import RandomDistribution
from pydrake.systems.framework import DiagramBuilder, InputPort, OutputPort
from pydrake.systems.primitives import ConstantVectorSource, RandomSource, Saturation

from gsp_drake.checks import check_number, is_integer
from gsp_drake.station.faults import (
    ActuationFault,
    FailedLeg,
    LegSensorFaults,
    SensorFault,
    SensorStep,
)


@dataclasses.dataclass
class FaultsConfig:
    """Sensor and actuator faults of a run (all off by default). Legs are numbered 1-6.

    - ``sensor_noise_std`` (m): Gaussian noise on each measured leg length, a new sample every
      step, drawn by Drake's RandomSource from the scenario's ``random_seed`` (the same seed gives
      the same run);
    - ``sensor_resolution`` (m): encoder quantization, r_measured = resolution · round(r /
      resolution);
    - ``sensor_delay_steps``: the controller and the estimator see the leg lengths and
      velocities of that many steps earlier;
    - ``stuck_leg`` from ``stuck_time`` (s): that leg's sensor keeps reporting the length it
      measured then; ``dropped_leg`` from ``dropped_time``: it reports NaN (no value). With no
      measured value the FK estimator has no pose and a controller no force: the run stops as
      diverged, naming the time and the signal; nothing downstream makes a value up;
    - ``force_saturation`` (N): every leg force is clipped to ± that (an amplifier limit below
      the plant's own effort limit);
    - ``failed_leg`` from ``failed_time`` (s): that leg's force is zero from then on.

    The faults act on the leg-length channel; leg velocities come from the plant (a separate
    velocity sensor), delayed by ``sensor_delay_steps`` like the lengths. With any sensor fault
    the measurement stream is a discrete-time system (``LegSensorFaults``) that the controller
    reads at the step it was made, and the FK estimator (itself discrete-time) one step later:
    the model then lags the measurement by one step (1 ms).
    """

    sensor_noise_std: float = 0.0
    sensor_resolution: float = 0.0
    sensor_delay_steps: int = 0
    stuck_leg: int | None = None
    stuck_time: float | None = None
    dropped_leg: int | None = None
    dropped_time: float | None = None
    force_saturation: float | None = None
    failed_leg: int | None = None
    failed_time: float | None = None

    def validate(self, *, duration: float = math.inf) -> "FaultsConfig":
        """ValueError naming the field and its value for a fault a run cannot have (each
        kind's own checks, ``FAULT_KINDS``); a fault's time must be in [0,
        ``duration``] (the run's, s).

        Returns:
            This section (checked).
        """
        check_faults(self, duration=duration)
        return self

    def kinds(self) -> "list[Fault]":
        """The faults this section switches on, one dataclass per kind."""
        return active_faults(self)


# --- The kinds of fault ------------------------------------------------------------------------

def _check_leg_fault(config: FaultsConfig, leg_field: str, time_field: str,
                     duration: float) -> None:
    """ValueError unless the leg and the time of a leg's fault are given together, the leg
    is a number 1-6 and the time in [0, ``duration``]."""
    leg, when = getattr(config, leg_field), getattr(config, time_field)
    if (leg is None) != (when is None):
        raise ValueError(f"faults.{leg_field} = {leg!r}: needs faults.{time_field} (and back)")
    if leg is not None:
        if isinstance(leg, bool) or leg not in range(1, 7):
            raise ValueError(f"faults.{leg_field} = {leg!r}: must be a leg number 1-6")
        check_number(f"faults.{time_field}", when, low=0.0, high=duration)


@dataclasses.dataclass(frozen=True)
class SensorNoiseFault(SensorFault):
    """``sensor_noise_std`` (m): Gaussian noise on each measured leg length, a new sample
    every step from Drake's ``RandomSource`` (seeded by the scenario's ``random_seed``)."""

    fields: ClassVar[tuple[str, ...]] = ("sensor_noise_std",)
    std: float

    @staticmethod
    def check(config: FaultsConfig, *, duration: float) -> None:
        check_number("faults.sensor_noise_std", config.sensor_noise_std, low=0.0, high=0.1)

    @staticmethod
    def active(config: FaultsConfig) -> bool:
        return bool(config.sensor_noise_std)

    @classmethod
    def from_config(cls, config: FaultsConfig) -> "SensorNoiseFault":
        return cls(float(config.sensor_noise_std))

    def measure(self, r: np.ndarray, step: SensorStep) -> np.ndarray:
        return r + self.std * step.noise()

    def noise_source(self, builder: DiagramBuilder, *, time_step: float) -> RandomSource:
        return builder.AddNamedSystem("sensor_noise", RandomSource(
            RandomDistribution.kGaussian, 6, sampling_interval_sec=time_step))


@dataclasses.dataclass(frozen=True)
class QuantizationFault(SensorFault):
    """``sensor_resolution`` (m): encoder quantization, r = resolution · round(r /
    resolution)."""

    fields: ClassVar[tuple[str, ...]] = ("sensor_resolution",)
    resolution: float

    @staticmethod
    def check(config: FaultsConfig, *, duration: float) -> None:
        check_number("faults.sensor_resolution", config.sensor_resolution, low=0.0, high=0.1)

    @staticmethod
    def active(config: FaultsConfig) -> bool:
        return bool(config.sensor_resolution)

    @classmethod
    def from_config(cls, config: FaultsConfig) -> "QuantizationFault":
        return cls(config.sensor_resolution)

    def measure(self, r: np.ndarray, step: SensorStep) -> np.ndarray:
        return self.resolution * np.round(r / self.resolution)


@dataclasses.dataclass(frozen=True)
class SensorDelayFault(SensorFault):
    """``sensor_delay_steps``: the controller and the estimator see the leg lengths and
    velocities of that many steps earlier."""

    fields: ClassVar[tuple[str, ...]] = ("sensor_delay_steps",)
    steps: int

    @staticmethod
    def check(config: FaultsConfig, *, duration: float) -> None:
        steps = config.sensor_delay_steps
        if not is_integer(steps) or not 0 <= steps <= 1000:
            raise ValueError(f"faults.sensor_delay_steps = {steps!r}: must be an integer in "
                             "[0, 1000]")

    @staticmethod
    def active(config: FaultsConfig) -> bool:
        return bool(config.sensor_delay_steps)

    @classmethod
    def from_config(cls, config: FaultsConfig) -> "SensorDelayFault":
        return cls(int(config.sensor_delay_steps))

    @property
    def delay_steps(self) -> int:
        return self.steps


@dataclasses.dataclass(frozen=True)
class StuckSensorFault(SensorFault):
    """``stuck_leg`` from ``stuck_time`` (s): that leg's sensor keeps reporting the length it
    measured then."""

    fields: ClassVar[tuple[str, ...]] = ("stuck_leg", "stuck_time")
    leg: int
    time: float

    @staticmethod
    def check(config: FaultsConfig, *, duration: float) -> None:
        _check_leg_fault(config, "stuck_leg", "stuck_time", duration)

    @staticmethod
    def active(config: FaultsConfig) -> bool:
        return config.stuck_leg is not None

    @classmethod
    def from_config(cls, config: FaultsConfig) -> "StuckSensorFault":
        return cls(typing.cast(int, config.stuck_leg), typing.cast(float, config.stuck_time))

    def measure(self, r: np.ndarray, step: SensorStep) -> np.ndarray:
        if step.t >= self.time - 1e-9 * step.h:
            leg, stuck = self.leg - 1, step.stuck
            if np.isnan(stuck[leg]):
                stuck[leg] = r[leg]
            r[leg] = stuck[leg]
        return r


@dataclasses.dataclass(frozen=True)
class DroppedSensorFault(SensorFault):
    """``dropped_leg`` from ``dropped_time`` (s): that leg's sensor reports NaN (no value):
    the run stops as diverged there, naming the time and the signal."""

    fields: ClassVar[tuple[str, ...]] = ("dropped_leg", "dropped_time")
    leg: int
    time: float

    @staticmethod
    def check(config: FaultsConfig, *, duration: float) -> None:
        _check_leg_fault(config, "dropped_leg", "dropped_time", duration)

    @staticmethod
    def active(config: FaultsConfig) -> bool:
        return config.dropped_leg is not None

    @classmethod
    def from_config(cls, config: FaultsConfig) -> "DroppedSensorFault":
        return cls(typing.cast(int, config.dropped_leg),
                   typing.cast(float, config.dropped_time))

    def measure(self, r: np.ndarray, step: SensorStep) -> np.ndarray:
        if step.t >= self.time - 1e-9 * step.h:
            r[self.leg - 1] = np.nan
        return r


@dataclasses.dataclass(frozen=True)
class ForceSaturationFault(ActuationFault):
    """``force_saturation`` (N): every leg force is clipped to ± that (Drake's
    ``Saturation``: an amplifier limit below the plant's own effort limit)."""

    fields: ClassVar[tuple[str, ...]] = ("force_saturation",)
    limit: float

    @staticmethod
    def check(config: FaultsConfig, *, duration: float) -> None:
        if config.force_saturation is not None:
            check_number("faults.force_saturation", config.force_saturation, low=0.0,
                         low_open=True)

    @staticmethod
    def active(config: FaultsConfig) -> bool:
        return config.force_saturation is not None

    @classmethod
    def from_config(cls, config: FaultsConfig) -> "ForceSaturationFault":
        return cls(typing.cast(float, config.force_saturation))

    def add(self, builder: DiagramBuilder) -> tuple[InputPort, OutputPort]:
        limit = np.full(6, float(self.limit))
        saturation = builder.AddNamedSystem("force_saturation", Saturation(-limit, limit))
        return saturation.get_input_port(), saturation.get_output_port()


@dataclasses.dataclass(frozen=True)
class FailedLegFault(ActuationFault):
    """``failed_leg`` from ``failed_time`` (s): that leg's force is zero from then on
    (``FailedLeg``)."""

    fields: ClassVar[tuple[str, ...]] = ("failed_leg", "failed_time")
    leg: int
    time: float

    @staticmethod
    def check(config: FaultsConfig, *, duration: float) -> None:
        _check_leg_fault(config, "failed_leg", "failed_time", duration)

    @staticmethod
    def active(config: FaultsConfig) -> bool:
        return config.failed_leg is not None

    @classmethod
    def from_config(cls, config: FaultsConfig) -> "FailedLegFault":
        return cls(typing.cast(int, config.failed_leg), typing.cast(float, config.failed_time))

    def add(self, builder: DiagramBuilder) -> tuple[InputPort, OutputPort]:
        failed = builder.AddNamedSystem("failed_leg", FailedLeg(self.leg, self.time))
        return failed.leg_forces_input, failed.applied_leg_forces_output


Fault = SensorNoiseFault | QuantizationFault | SensorDelayFault | StuckSensorFault | \
    DroppedSensorFault | ForceSaturationFault | FailedLegFault
"""A fault of a run: one dataclass per kind."""
FaultKind = type[SensorNoiseFault] | type[QuantizationFault] | type[SensorDelayFault] | \
    type[StuckSensorFault] | type[DroppedSensorFault] | type[ForceSaturationFault] | \
    type[FailedLegFault]
FAULT_KINDS: tuple[FaultKind, ...] = (
    SensorNoiseFault, QuantizationFault, SensorDelayFault, StuckSensorFault, DroppedSensorFault,
    ForceSaturationFault, FailedLegFault)
"""Every kind, in the order they are checked and act (sensor faults in the measurement, then
the actuation chain from the command on)."""


def check_faults(config: FaultsConfig, *, duration: float = math.inf) -> None:
    """Each kind's checks of ``config`` (ValueError naming the first bad field)."""
    for kind in FAULT_KINDS:
        kind.check(config, duration=duration)


def active_faults(config: FaultsConfig) -> list[Fault]:
    """The faults ``config`` switches on, one dataclass each, in ``FAULT_KINDS``' order."""
    return [kind.from_config(config) for kind in FAULT_KINDS if kind.active(config)]


def add_sensor_faults(builder: DiagramBuilder, config: FaultsConfig, *, lengths: OutputPort,
                      velocities: OutputPort, time_step: float, initial_lengths: np.ndarray
                      ) -> tuple[LegSensorFaults | None, RandomSource | None, OutputPort,
                                 OutputPort]:
    """The sensor faults of ``config`` on the encoders' ``lengths`` and ``velocities``:
    (their system, its noise source, the measured lengths, the measured velocities); with
    none, (None, None, ``lengths``, ``velocities``). ``initial_lengths``: the readings at
    rest, which the delay buffer starts from."""
    sensor = [f for f in active_faults(config) if isinstance(f, SensorFault)]
    if not sensor:
        return None, None, lengths, velocities
    system = builder.AddNamedSystem("leg_sensor_faults",
                                    LegSensorFaults(sensor, time_step, initial_lengths))
    builder.Connect(lengths, system.leg_lengths_input)
    builder.Connect(velocities, system.leg_velocities_input)
    noise = next((source for fault in sensor
                  if (source := fault.noise_source(builder, time_step=time_step)) is not None),
                 None)
    if noise is not None:
        builder.Connect(noise.get_output_port(), system.noise_input)
    else:
        zeros = builder.AddNamedSystem("no_noise", ConstantVectorSource(np.zeros(6)))
        builder.Connect(zeros.get_output_port(), system.noise_input)
    return (system, noise, system.measured_leg_lengths_output,
            system.measured_leg_velocities_output)


def add_actuation_faults(builder: DiagramBuilder, config: FaultsConfig
                         ) -> list[tuple[InputPort, OutputPort]]:
    """The actuation faults of ``config`` added to ``builder``, in order: each one's (leg
    forces' input, forces passed on), not yet connected to one another."""
    return [fault.add(builder) for fault in active_faults(config)
            if isinstance(fault, ActuationFault)]
