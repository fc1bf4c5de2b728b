"""The workspace the learned initial guesses are trained on and the studies sample from."""

import dataclasses

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gsp_drake.geometry import GspGeometry
from gsp_drake.kinematics.poses import inverse_kinematics, leg_jacobian, rpy_quaternion


@dataclasses.dataclass(frozen=True)
class Workspace:
    """Poses around the home pose: p = p_home + t with |t_x|, |t_y| <= translation_xy, |t_z| <=
    translation_z, and R = Rz(yaw) Ry(pitch) Rx(roll) with each angle within rotation_deg.
    Poses whose legs come within stroke_margin of a stroke limit, or whose leg Jacobian has a
    condition number above max_condition (near a singularity), are rejected.

    Attributes:
        translation_xy: the largest |t_x| and |t_y| (m).
        translation_z: the largest |t_z| (m).
        rotation_deg: the largest roll, pitch and yaw (°).
        stroke_margin: how far inside the stroke every leg stays (m).
        max_condition: the largest leg Jacobian condition number, >= 1.

    Raises:
        ValueError: a negative or non-finite field, or ``max_condition`` below 1.
    """

    translation_xy: float = 0.08
    translation_z: float = 0.06
    rotation_deg: float = 8.0
    stroke_margin: float = 0.01
    max_condition: float = 50.0

    def __post_init__(self) -> None:
        for field in dataclasses.fields(self):
            value = getattr(self, field.name)
            if not (np.isfinite(value) and value >= 0):
                raise ValueError(f"Workspace.{field.name} must be finite and >= 0, got {value}")
        if self.max_condition < 1:
            raise ValueError(f"Workspace.max_condition must be >= 1, got {self.max_condition}")

    def arrays(self) -> np.ndarray:
        """The fields as a float array, in field order (stored with a trained model).

        Returns:
            (5,) the field values.
        """
        return np.array([getattr(self, f.name) for f in dataclasses.fields(self)], dtype=float)

    @classmethod
    def from_arrays(cls, values: np.ndarray) -> "Workspace":
        """The workspace ``arrays`` stored.

        Args:
            values: what ``arrays`` returned.

        Returns:
            The workspace.
        """
        return cls(*[float(v) for v in values])


def is_admissible(geometry: GspGeometry, workspace: Workspace, position: ArrayLike,
                  quaternion: ArrayLike) -> NDArray[np.bool_]:
    """Which poses keep every leg inside the stroke (with margin) and stay well conditioned."""
    r = inverse_kinematics(geometry, position, quaternion)
    low, high = geometry.stroke_limits
    margin = workspace.stroke_margin
    inside = np.all((r >= low + margin) & (r <= high - margin), axis=-1)
    condition = np.linalg.cond(leg_jacobian(geometry, position, quaternion))
    return inside & (condition <= workspace.max_condition)


def sample_poses(geometry: GspGeometry, workspace: Workspace, count: int,
                 rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """``count`` admissible poses drawn uniformly from the workspace box (rejection sampling).

    Args:
        geometry: the platform.
        workspace: the box and its limits.
        count: how many poses, >= 1.
        rng: the random generator drawn from.

    Returns:
        (position (count, 3), quaternion (count, 4)).

    Raises:
        ValueError: ``count`` below 1, or (almost) no admissible pose in the workspace.
    """
    if count < 1:
        raise ValueError(f"count must be >= 1, got {count}")
    positions, quaternions, have = [], [], 0
    limits = np.array([workspace.translation_xy, workspace.translation_xy,
                       workspace.translation_z])
    angle = np.deg2rad(workspace.rotation_deg)
    for _ in range(100):
        n = max(2 * (count - have), 16)
        t = rng.uniform(-1, 1, size=(n, 3)) * limits
        rpy = rng.uniform(-1, 1, size=(n, 3)) * angle
        p = geometry.home_position + t
        q = rpy_quaternion(rpy[:, 0], rpy[:, 1], rpy[:, 2])
        keep = is_admissible(geometry, workspace, p, q)
        positions.append(p[keep])
        quaternions.append(q[keep])
        have += int(keep.sum())
        if have >= count:
            return np.concatenate(positions)[:count], np.concatenate(quaternions)[:count]
    raise ValueError("the workspace has (almost) no admissible pose for this geometry: check "
                     "stroke_limits, home_position and the workspace ranges")
