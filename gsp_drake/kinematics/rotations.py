"""Quaternion helpers (Hamilton convention, scalar first: q = (w, x, y, z)), batched over
leading axes."""

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray


def quaternion_multiply(p: ArrayLike, q: ArrayLike) -> NDArray[np.float64]:
    """Hamilton product p ⊗ q."""
    pw, px, py, pz = np.moveaxis(np.asarray(p, dtype=float), -1, 0)
    qw, qx, qy, qz = np.moveaxis(np.asarray(q, dtype=float), -1, 0)
    return np.stack(
        [
            pw * qw - px * qx - py * qy - pz * qz,
            pw * qx + px * qw + py * qz - pz * qy,
            pw * qy - px * qz + py * qw + pz * qx,
            pw * qz + px * qy - py * qx + pz * qw,
        ],
        axis=-1,
    )


def quaternion_conjugate(q: ArrayLike) -> NDArray[np.float64]:
    """The conjugate (w, -x, -y, -z): the inverse rotation of a unit quaternion."""
    q = np.asarray(q, dtype=float)
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def rotation_matrix(q: ArrayLike) -> NDArray[np.float64]:
    """R(q) for unit quaternions q (..., 4) -> (..., 3, 3)."""
    w, x, y, z = np.moveaxis(np.asarray(q, dtype=float), -1, 0)
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        axis=-2,
    )


@njit(cache=True)
def rotation_matrix_of(w: float, x: float, y: float, z: float) -> NDArray[np.float64]:
    """R (3, 3) of one unit quaternion, compiled: the form ``rotation_matrix`` batches, for the
    small kernels of the loop."""
    R = np.empty((3, 3))
    R[0, 0], R[0, 1], R[0, 2] = 1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)
    R[1, 0], R[1, 1], R[1, 2] = 2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)
    R[2, 0], R[2, 1], R[2, 2] = 2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)
    return R


def quaternion_from_rotation_vector(v: ArrayLike) -> NDArray[np.float64]:
    """Unit quaternion of the rotation by |v| about v/|v| (..., 3) -> (..., 4)."""
    v = np.asarray(v, dtype=float)
    angle = np.linalg.norm(v, axis=-1, keepdims=True)
    half = 0.5 * angle
    # sin(half)/angle, with its limit 1/2 at angle -> 0.
    scale = np.where(angle > 1e-12, np.sin(half) / np.where(angle > 1e-12, angle, 1.0), 0.5)
    return np.concatenate([np.cos(half), scale * v], axis=-1)


def rotation_angle_between(q1: ArrayLike, q2: ArrayLike) -> NDArray[np.float64]:
    """Angle (rad) of the relative rotation between unit quaternions q1 and q2 (atan2 form,
    accurate down to round-off, unlike arccos of the dot product)."""
    relative = quaternion_multiply(quaternion_conjugate(q1), q2)
    return 2.0 * np.arctan2(np.linalg.norm(relative[..., 1:], axis=-1),
                            np.abs(relative[..., 0]))


def left_matrix(q: ArrayLike) -> NDArray[np.float64]:
    """L(q) with q ⊗ p = L(q) p, (..., 4) -> (..., 4, 4)."""
    w, x, y, z = np.moveaxis(np.asarray(q, dtype=float), -1, 0)
    return np.stack(
        [
            np.stack([w, -x, -y, -z], -1),
            np.stack([x, w, -z, y], -1),
            np.stack([y, z, w, -x], -1),
            np.stack([z, -y, x, w], -1),
        ],
        axis=-2,
    )


def right_matrix(q: ArrayLike) -> NDArray[np.float64]:
    """R(q) with p ⊗ q = R(q) p, (..., 4) -> (..., 4, 4)."""
    w, x, y, z = np.moveaxis(np.asarray(q, dtype=float), -1, 0)
    return np.stack(
        [
            np.stack([w, -x, -y, -z], -1),
            np.stack([x, w, z, -y], -1),
            np.stack([y, -z, w, x], -1),
            np.stack([z, y, -x, w], -1),
        ],
        axis=-2,
    )
