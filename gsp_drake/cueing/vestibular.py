"""What the driver perceives: a linear model of the vestibular system (otoliths for the
specific force, semicircular canals for the angular velocity), applied to the vehicle's motion
and to the platform's, and the cue's quality as the perceived error and its lag.

Models, per head axis (the same dynamics on each axis; thresholds are left out: the errors are
those of the linear sensors):

- Otoliths (Young, L. R. & Meiry, J. L., "A revised dynamic otolith model", Aerospace Medicine
  39(6), 1968; in the time-constant form Telban & Cardullo use, NASA CR-2005-213747, 2005):

      f̂ / f = K (τ_a s + 1) / ((τ_L s + 1)(τ_S s + 1)),  K = 0.4, τ_a = 13.2 s,
      τ_L = 5.33 s, τ_S = 0.66 s

  (Young & Meiry's 1.5 (s + 0.076) / ((s + 0.19)(s + 1.5)) has the same gain and time
  constants of 13.2, 5.26 and 0.67 s): a steady gain of K = 0.4, rising to ~0.9 near 0.5
  rad/s (a lead: the otoliths sense a change of force more than a sustained one), falling
  beyond ~1.5 rad/s.
- Semicircular canals (the torsion-pendulum model with adaptation, as in Telban & Cardullo
  2005 after Zacharias, G. L., "Motion cue models for pilot-vehicle analysis", AMRL-TR-78-2,
  1978):

      ω̂ / ω = τ_a τ_L s² / ((τ_a s + 1)(τ_L s + 1)(τ_S s + 1)),  τ_L = 5.73 s,
      τ_S = 0.005 s, τ_a = 80 s

  a band-pass of about unit gain from ~0.5 rad/s to 1/τ_S = 200 rad/s: a sustained
  rotation fades from the canals (zero steady gain).

Perceived signals are computed with ``scipy.signal.lsim`` from the steady state of the first
sample (a person who has been still, or in that motion, for a long time), so a platform that
starts at rest is not "felt" starting up.
"""

import dataclasses
from typing import Any

import numpy as np
from numpy.typing import ArrayLike
from scipy import signal

from gsp_drake.cueing.motion_csv import VehicleMotion
from gsp_drake.cueing.washout import STANDARD_GRAVITY
from gsp_drake.errors import shorten
from gsp_drake.kinematics.rotations import (
    quaternion_conjugate,
    quaternion_multiply,
    rotation_matrix,
)

NO_SIGNAL = 1e-6  # a perceived signal whose standard deviation is below this has no lag


@dataclasses.dataclass(frozen=True)
class OtolithModel:
    """K (τ_a s + 1) / ((τ_L s + 1)(τ_S s + 1)), Young & Meiry 1968."""

    gain: float = 0.4
    lead: float = 13.2  # τ_a, s
    long: float = 5.33  # τ_L, s
    short: float = 0.66  # τ_S, s

    def transfer_function(self) -> tuple[np.ndarray, np.ndarray]:
        """(numerator, denominator), highest power first."""
        return (self.gain * np.array([self.lead, 1.0]),
                np.polymul([self.long, 1.0], [self.short, 1.0]))

    @property
    def steady_gain(self) -> float:
        """The gain to a sustained specific force: K."""
        return self.gain


@dataclasses.dataclass(frozen=True)
class CanalModel:
    """τ_a τ_L s² / ((τ_a s + 1)(τ_L s + 1)(τ_S s + 1)), Telban & Cardullo 2005."""

    long: float = 5.73  # τ_L, s
    short: float = 0.005  # τ_S, s
    adaptation: float = 80.0  # τ_a, s

    def transfer_function(self) -> tuple[np.ndarray, np.ndarray]:
        """(numerator, denominator), highest power first."""
        return (np.array([self.adaptation * self.long, 0.0, 0.0]),
                np.polymul(np.polymul([self.adaptation, 1.0], [self.long, 1.0]),
                           [self.short, 1.0]))

    @property
    def steady_gain(self) -> float:
        """The gain to a sustained rotation: none."""
        return 0.0


OTOLITHS = OtolithModel()
CANALS = CanalModel()


def _uniform_time(time: ArrayLike) -> tuple[np.ndarray, float]:
    time = np.asarray(time, dtype=float)
    if time.ndim != 1 or len(time) < 2 or not np.all(np.isfinite(time)):
        raise ValueError(f"time must be (N,) finite with N >= 2, got shape {time.shape}")
    steps = np.diff(time)
    step = float(np.mean(steps))
    if not (step > 0 and np.all(np.abs(steps - step) <= 1e-6 * step)):
        raise ValueError(f"time must be equally spaced (resample it first: "
                         f"gsp_drake.cueing.motion_csv.resample); steps range "
                         f"{shorten(float(steps.min()))} to {shorten(float(steps.max()))} s")
    return time, step


def _perceive(time: np.ndarray, values: ArrayLike, model: OtolithModel | CanalModel, what: str
              ) -> np.ndarray:
    values = np.asarray(values, dtype=float)
    if values.shape != (len(time), 3) or not np.all(np.isfinite(values)):
        raise ValueError(f"{what} must be finite (N, 3) with N = {len(time)}, got shape "
                         f"{values.shape}")
    numerator, denominator = model.transfer_function()
    A, B, C, D = signal.tf2ss(numerator, denominator)
    # Three independent axes: a block-diagonal MIMO system, one lsim call.
    big_A = np.kron(np.eye(3), A)
    big_B = np.kron(np.eye(3), B)
    big_C = np.kron(np.eye(3), C)
    big_D = np.kron(np.eye(3), D)
    # Steady state of the first sample: 0 = A x + B u0.
    x0 = -np.linalg.solve(big_A, big_B @ values[0])
    _, output, _ = signal.lsim((big_A, big_B, big_C, big_D), values, time - time[0], X0=x0)
    return np.asarray(output).reshape(len(time), 3)


def perceived(time: ArrayLike, specific_force: ArrayLike, angular_velocity: ArrayLike, *,
              otoliths: OtolithModel = OTOLITHS, canals: CanalModel = CANALS
              ) -> tuple[np.ndarray, np.ndarray]:
    """(perceived specific force (N, 3), perceived angular velocity (N, 3)) of a motion
    sampled at equally spaced ``time`` (N,), head frame, each axis through its organ's
    transfer function from the steady state of the first sample."""
    time, _ = _uniform_time(time)
    return (_perceive(time, specific_force, otoliths, "specific_force"),
            _perceive(time, angular_velocity, canals, "angular_velocity"))


def platform_motion(time: ArrayLike, position: ArrayLike, quaternion: ArrayLike, *,
                    head_offset: ArrayLike = (0.0, 0.0, 0.0),
                    gravity: float = STANDARD_GRAVITY) -> VehicleMotion:
    """The specific force and angular velocity a person on the platform receives, in the
    platform frame, from its poses (p_BoPo_B (N, 3), quaternions of R_BP (N, 4)) sampled at
    equally spaced ``time``: the head at ``head_offset`` (platform frame) from the platform
    origin, a_B its acceleration (second differences), f = R_BPᵀ (a_B + g e_z) and ω from
    2 q* ⊗ q̇ (central differences; one-sided at the ends)."""
    time, step = _uniform_time(time)
    position = np.asarray(position, dtype=float)
    quaternion = np.asarray(quaternion, dtype=float)
    if position.shape != (len(time), 3) or quaternion.shape != (len(time), 4):
        raise ValueError(f"position (N, 3) and quaternion (N, 4) with N = {len(time)}, got "
                         f"{position.shape} and {quaternion.shape}")
    R = rotation_matrix(quaternion)
    head = position + np.einsum("nij,j->ni", R, np.asarray(head_offset, dtype=float))
    acceleration = np.empty_like(head)
    acceleration[1:-1] = (head[2:] - 2.0 * head[1:-1] + head[:-2]) / step ** 2
    acceleration[0], acceleration[-1] = acceleration[1], acceleration[-2]
    specific_force = np.einsum("nji,nj->ni", R, acceleration + np.array([0.0, 0.0, gravity]))
    rate = np.gradient(quaternion, step, axis=0)
    angular_velocity = 2.0 * quaternion_multiply(quaternion_conjugate(quaternion), rate)[:, 1:]
    return VehicleMotion(time=time, specific_force=specific_force,
                         angular_velocity=angular_velocity)


def lag(reference: np.ndarray, delayed: np.ndarray, time_step: float, max_lag: float
        ) -> float | None:
    """The delay (s) of ``delayed`` behind ``reference`` that maximises their
    cross-correlation (means removed), searched within ±``max_lag``; None when either
    signal has (next to) no variation, or when the best is at the edge of the search (the
    correlation peaks beyond ±``max_lag``: no lag found)."""
    reference = np.asarray(reference, float) - np.mean(reference)
    delayed = np.asarray(delayed, float) - np.mean(delayed)
    if np.std(reference) < NO_SIGNAL or np.std(delayed) < NO_SIGNAL:
        return None
    correlation = signal.correlate(delayed, reference, mode="full", method="fft")
    lags = signal.correlation_lags(len(delayed), len(reference), mode="full")
    edge = int(round(max_lag / time_step))
    window = np.abs(lags) <= edge
    best = int(lags[window][np.argmax(correlation[window])])
    return None if abs(best) == edge else float(best * time_step)


def perception_errors(vehicle: VehicleMotion, platform: VehicleMotion, *,
                      max_lag: float = 5.0, otoliths: OtolithModel = OTOLITHS,
                      canals: CanalModel = CANALS) -> dict[str, dict[str, dict[str, Any]]]:
    """The cue's quality: per head axis, the RMS and peak of the perceived error (platform
    minus vehicle, through the same vestibular model) of the specific force (m/s²) and the
    angular velocity (rad/s), and the lag of the platform's perceived signal behind the
    vehicle's (s, by cross-correlation within ±``max_lag``; None for an axis without
    motion or without a correlation peak within ±``max_lag``). Both motions on the same
    equally spaced time."""
    time, step = _uniform_time(vehicle.time)
    if len(platform.time) != len(time) or not np.allclose(platform.time, time, rtol=0,
                                                          atol=1e-9 * max(1.0, time[-1])):
        raise ValueError("vehicle and platform motions must share their time samples")
    vehicle_f, vehicle_w = perceived(time, vehicle.specific_force, vehicle.angular_velocity,
                                     otoliths=otoliths, canals=canals)
    platform_f, platform_w = perceived(time, platform.specific_force,
                                       platform.angular_velocity, otoliths=otoliths,
                                       canals=canals)
    out: dict[str, dict[str, dict[str, Any]]] = {}
    for key, unit, wanted, got in (("specific_force", "m_s2", vehicle_f, platform_f),
                                   ("angular_velocity", "rad_s", vehicle_w, platform_w)):
        axes: dict[str, dict[str, Any]] = {}
        for k, axis in enumerate("xyz"):
            error = got[:, k] - wanted[:, k]
            axes[axis] = {f"rms_error_{unit}": float(np.sqrt(np.mean(error ** 2))),
                          f"peak_error_{unit}": float(np.max(np.abs(error))),
                          "lag_s": lag(wanted[:, k], got[:, k], step, max_lag)}
        out[f"perceived_{key}"] = axes
    return out
