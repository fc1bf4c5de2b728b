"""Desired platform-pose trajectories with exact first and second derivatives, and the leg
lengths, velocities and accelerations they ask for.

A trajectory has six channels, (x, y, z) offsets from the home position (m) and (roll, pitch,
yaw) of R_BP = Rz(yaw) Ry(pitch) Rx(roll) (rad); each is a sum of terms with closed-form
derivatives.
"""

import dataclasses

import numpy as np

CHANNELS = ("x", "y", "z", "roll", "pitch", "yaw")


@dataclasses.dataclass
class Term:
    """One term of a channel.

    kind "sine": amplitude * sin(2π frequency t + phase).
    kind "ramp": amplitude * s((t - start) / duration), s the quintic smooth step 0 -> 1.
    kind "constant": amplitude.
    """

    kind: str = "constant"
    amplitude: float = 0.0
    frequency: float = 0.0
    phase: float = 0.0
    start: float = 0.0
    duration: float = 1.0

    def validate(self, where):
        if self.kind not in ("sine", "ramp", "constant"):
            raise ValueError(f"{where}: kind must be 'sine', 'ramp' or 'constant', got "
                             f"{self.kind!r}")
        values = (self.amplitude, self.frequency, self.phase, self.start, self.duration)
        if not all(np.isfinite(values)):
            raise ValueError(f"{where}: every value must be finite")
        if self.kind == "sine" and self.frequency < 0:
            raise ValueError(f"{where}: frequency must be >= 0, got {self.frequency}")
        if self.kind == "ramp" and self.duration <= 0:
            raise ValueError(f"{where}: duration must be positive, got {self.duration}")

    def evaluate(self, t):
        """(value, first, second derivative) at time t."""
        if self.kind == "constant":
            return self.amplitude, 0.0, 0.0
        if self.kind == "sine":
            w = 2 * np.pi * self.frequency
            arg = w * t + self.phase
            a = self.amplitude
            return a * np.sin(arg), a * w * np.cos(arg), -a * w * w * np.sin(arg)
        u = (t - self.start) / self.duration
        if u <= 0:
            return 0.0, 0.0, 0.0
        if u >= 1:
            return self.amplitude, 0.0, 0.0
        a, d = self.amplitude, self.duration
        s = u ** 3 * (10 - 15 * u + 6 * u * u)
        ds = 30 * u * u * (1 - u) ** 2
        dds = 60 * u * (1 - u) * (1 - 2 * u)
        return a * s, a * ds / d, a * dds / (d * d)


@dataclasses.dataclass
class TrajectoryConfig:
    """The six channels, each a list of terms (an absent channel stays at zero)."""

    x: list[Term] = dataclasses.field(default_factory=list)
    y: list[Term] = dataclasses.field(default_factory=list)
    z: list[Term] = dataclasses.field(default_factory=list)
    roll: list[Term] = dataclasses.field(default_factory=list)
    pitch: list[Term] = dataclasses.field(default_factory=list)
    yaw: list[Term] = dataclasses.field(default_factory=list)

    def validate(self):
        for channel in CHANNELS:
            for k, term in enumerate(getattr(self, channel)):
                term.validate(f"trajectory.{channel}[{k}]")


def _axis_rotation(axis, angle):
    """R, dR/dθ, d²R/dθ² of the rotation by angle about a coordinate axis."""
    c, s = np.cos(angle), np.sin(angle)
    i, j = [(1, 2), (2, 0), (0, 1)][axis]
    R = np.eye(3)
    R[i, i], R[i, j], R[j, i], R[j, j] = c, -s, s, c
    dR = np.zeros((3, 3))
    dR[i, i], dR[i, j], dR[j, i], dR[j, j] = -s, -c, c, -s
    ddR = np.zeros((3, 3))
    ddR[i, i], ddR[i, j], ddR[j, i], ddR[j, j] = -c, s, -s, -c
    return R, dR, ddR


class PoseTrajectory:
    """p_BoPo_B(t) and R_BP(t) with their first and second time derivatives."""

    def __init__(self, geometry, config):
        config.validate()
        self.geometry = geometry
        self.config = config
        self._terms = [getattr(config, c) for c in CHANNELS]

    def channels(self, t):
        """(value, rate, acceleration), each (6,), of the six channels at t."""
        out = np.zeros((3, 6))
        for k, terms in enumerate(self._terms):
            for term in terms:
                out[:, k] += term.evaluate(t)
        return out

    def pose(self, t):
        """(position, R_BP, velocity, R_dot, acceleration, R_ddot) at t."""
        value, rate, acc = self.channels(t)
        p = self.geometry.home_position + value[:3]
        Rz, dRz, ddRz = _axis_rotation(2, value[5])
        Ry, dRy, ddRy = _axis_rotation(1, value[4])
        Rx, dRx, ddRx = _axis_rotation(0, value[3])
        # Factors A = Rz(yaw), B = Ry(pitch), C = Rx(roll), each a function of its own angle.
        A, Ad, Add = Rz, dRz * rate[5], ddRz * rate[5] ** 2 + dRz * acc[5]
        B, Bd, Bdd = Ry, dRy * rate[4], ddRy * rate[4] ** 2 + dRy * acc[4]
        C, Cd, Cdd = Rx, dRx * rate[3], ddRx * rate[3] ** 2 + dRx * acc[3]
        R = A @ B @ C
        R_dot = Ad @ B @ C + A @ Bd @ C + A @ B @ Cd
        R_ddot = (Add @ B @ C + A @ Bdd @ C + A @ B @ Cdd
                  + 2 * (Ad @ Bd @ C + Ad @ B @ Cd + A @ Bd @ Cd))
        return p, R, rate[:3], R_dot, acc[:3], R_ddot

    def legs(self, t):
        """Desired leg lengths, velocities and accelerations (each (6,)) at t."""
        p, R, v, R_dot, a, R_ddot = self.pose(t)
        b = self.geometry.platform_points.T
        legs = (p[:, None] + R @ b - self.geometry.base_points.T)
        legs_dot = v[:, None] + R_dot @ b
        legs_ddot = a[:, None] + R_ddot @ b
        r = np.linalg.norm(legs, axis=0)
        r_dot = np.einsum("ij,ij->j", legs, legs_dot) / r
        r_ddot = (np.einsum("ij,ij->j", legs_dot, legs_dot)
                  + np.einsum("ij,ij->j", legs, legs_ddot) - r_dot ** 2) / r
        return r, r_dot, r_ddot
