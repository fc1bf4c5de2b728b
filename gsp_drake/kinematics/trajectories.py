"""Desired platform-pose trajectories with exact first and second derivatives, and the leg
lengths, velocities and accelerations they ask for.

A trajectory has six channels, (x, y, z) offsets from the home position (m) and (roll, pitch,
yaw) of R_BP = Rz(yaw) Ry(pitch) Rx(roll) (rad); each is a sum of terms with closed-form
derivatives.
"""

import dataclasses
import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

from gsp_drake.geometry import GspGeometry

_Array = NDArray[np.float64]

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

    def validate(self, where: str) -> None:
        """Raises ValueError naming ``where`` for an unknown kind or a bad value."""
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


@dataclasses.dataclass
class TrajectoryConfig:
    """The six channels, each a list of terms (an absent channel stays at zero)."""

    x: list[Term] = dataclasses.field(default_factory=list)
    y: list[Term] = dataclasses.field(default_factory=list)
    z: list[Term] = dataclasses.field(default_factory=list)
    roll: list[Term] = dataclasses.field(default_factory=list)
    pitch: list[Term] = dataclasses.field(default_factory=list)
    yaw: list[Term] = dataclasses.field(default_factory=list)

    def validate(self) -> None:
        """Raises ValueError naming the first bad term."""
        for channel in CHANNELS:
            for k, term in enumerate(getattr(self, channel)):
                term.validate(f"trajectory.{channel}[{k}]")


_KINDS = {"constant": 0, "sine": 1, "ramp": 2}


@njit(cache=True)
def _legs_kernel(t: float, terms: _Array, home: _Array, base: _Array, platform: _Array
                 ) -> tuple[_Array, _Array, _Array, _Array, _Array]:
    """The desired pose and leg lengths at t: (r, ṙ, r̈, p, quaternion w-x-y-z), with the
    exact derivatives of R(t) = Rz(yaw) Ry(pitch) Rx(roll)."""
    ch = np.zeros((3, 6))
    for m in range(terms.shape[0]):
        kind, k, a, f, phase, start, duration = terms[m]
        k = int(k)
        if kind == 0:
            ch[0, k] += a
        elif kind == 1:
            w = 2.0 * math.pi * f
            arg = w * t + phase
            ch[0, k] += a * math.sin(arg)
            ch[1, k] += a * w * math.cos(arg)
            ch[2, k] -= a * w * w * math.sin(arg)
        else:
            u = (t - start) / duration
            if u >= 1.0:
                ch[0, k] += a
            elif u > 0.0:
                ch[0, k] += a * u ** 3 * (10.0 - 15.0 * u + 6.0 * u * u)
                ch[1, k] += a * 30.0 * u * u * (1.0 - u) ** 2 / duration
                ch[2, k] += a * 60.0 * u * (1.0 - u) * (1.0 - 2.0 * u) / (duration * duration)
    mats = np.zeros((3, 3, 3, 3))  # [axis x/y/z, derivative order, 3, 3]
    for axis in range(3):
        angle, rate, acc = ch[0, 3 + axis], ch[1, 3 + axis], ch[2, 3 + axis]
        c, s = math.cos(angle), math.sin(angle)
        i, j = (1, 2) if axis == 0 else ((2, 0) if axis == 1 else (0, 1))
        R = mats[axis, 0]
        for d in range(3):
            R[d, d] = 1.0
        R[i, i], R[i, j], R[j, i], R[j, j] = c, -s, s, c
        D = np.zeros((3, 3))
        D[i, i], D[i, j], D[j, i], D[j, j] = -s, -c, c, -s
        DD = np.zeros((3, 3))
        DD[i, i], DD[i, j], DD[j, i], DD[j, j] = -c, s, -s, -c
        mats[axis, 1] = D * rate
        mats[axis, 2] = DD * rate * rate + D * acc
    Rx, Ry, Rz = mats[0], mats[1], mats[2]  # each [R, Ṙ, R̈]
    R = Rz[0] @ Ry[0] @ Rx[0]
    R1 = Rz[1] @ Ry[0] @ Rx[0] + Rz[0] @ Ry[1] @ Rx[0] + Rz[0] @ Ry[0] @ Rx[1]
    R2 = (Rz[2] @ Ry[0] @ Rx[0] + Rz[0] @ Ry[2] @ Rx[0] + Rz[0] @ Ry[0] @ Rx[2]
          + 2.0 * (Rz[1] @ Ry[1] @ Rx[0] + Rz[1] @ Ry[0] @ Rx[1] + Rz[0] @ Ry[1] @ Rx[1]))
    p = home + ch[0, :3]
    r = np.empty(6)
    r1 = np.empty(6)
    r2 = np.empty(6)
    for n in range(6):
        b = platform[n]
        leg = p + R @ b - base[n]
        leg1 = ch[1, :3] + R1 @ b
        leg2 = ch[2, :3] + R2 @ b
        length = math.sqrt(leg @ leg)
        rate = (leg @ leg1) / length
        r[n] = length
        r1[n] = rate
        r2[n] = (leg1 @ leg1 + leg @ leg2 - rate * rate) / length
    # Quaternion of R (Shepperd), w >= 0.
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    q = np.empty(4)
    if tr > 0.0:
        S = math.sqrt(tr + 1.0) * 2.0
        q[0] = 0.25 * S
        q[1] = (R[2, 1] - R[1, 2]) / S
        q[2] = (R[0, 2] - R[2, 0]) / S
        q[3] = (R[1, 0] - R[0, 1]) / S
    elif R[0, 0] > R[1, 1] and R[0, 0] > R[2, 2]:
        S = math.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2]) * 2.0
        q[0] = (R[2, 1] - R[1, 2]) / S
        q[1] = 0.25 * S
        q[2] = (R[0, 1] + R[1, 0]) / S
        q[3] = (R[0, 2] + R[2, 0]) / S
    elif R[1, 1] > R[2, 2]:
        S = math.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2]) * 2.0
        q[0] = (R[0, 2] - R[2, 0]) / S
        q[1] = (R[0, 1] + R[1, 0]) / S
        q[2] = 0.25 * S
        q[3] = (R[1, 2] + R[2, 1]) / S
    else:
        S = math.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1]) * 2.0
        q[0] = (R[1, 0] - R[0, 1]) / S
        q[1] = (R[0, 2] + R[2, 0]) / S
        q[2] = (R[1, 2] + R[2, 1]) / S
        q[3] = 0.25 * S
    if q[0] < 0.0:
        q = -q
    return r, r1, r2, p, q


class PoseTrajectory:
    """p_BoPo_B(t) and R_BP(t) through IK: the desired leg lengths with their exact first and
    second time derivatives (closed form, compiled: a run evaluates it at each of its steps
    before it starts)."""

    def __init__(self, geometry: GspGeometry, config: TrajectoryConfig) -> None:
        config.validate()
        self.geometry = geometry
        self.config = config
        rows = [[_KINDS[term.kind], k, term.amplitude, term.frequency, term.phase, term.start,
                 term.duration] for k, channel in enumerate(CHANNELS)
                for term in getattr(config, channel)]
        self._packed = np.array(rows, dtype=float).reshape(-1, 7)
        self._home = np.array(geometry.home_position)
        self._base = np.ascontiguousarray(geometry.base_points)
        self._platform = np.ascontiguousarray(geometry.platform_points)

    def evaluate(self, t: float) -> tuple[_Array, _Array, _Array, _Array, _Array]:
        """(r_g, ṙ_g, r̈_g, p, quaternion w-x-y-z) at t, compiled."""
        return _legs_kernel(float(t), self._packed, self._home, self._base, self._platform)
