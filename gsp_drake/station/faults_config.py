"""The faults' section of a scenario (``faults:``); the systems that make them are
``gsp_drake.station.faults``."""

import dataclasses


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

    def sensor_faults(self):
        return bool(self.sensor_resolution or self.stuck_leg or self.dropped_leg)
