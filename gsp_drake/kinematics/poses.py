"""Poses of the platform and what they give: leg vectors and lengths (inverse kinematics),
the leg Jacobian and the dual quaternion of a pose.

Poses are p_BoPo_B (the platform origin in the base frame, m) and the unit quaternion
(w, x, y, z) of R_BP. The dual quaternion is rho = [zeta; eta] with zeta the rotation
quaternion and eta = 1/2 (0, p) ⊗ zeta (paper Sec. 3.1).
"""

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gsp_drake.geometry import GspGeometry
from gsp_drake.jacobian import leg_jacobians
from gsp_drake.kinematics.rotations import (
    quaternion_conjugate,
    quaternion_from_rotation_vector,
    quaternion_multiply,
    rotation_matrix,
)

QUATERNION_NORM_TOLERANCE = 1e-6


def _as_pose_arrays(position: ArrayLike, quaternion: ArrayLike
                    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    position = np.asarray(position, dtype=float)
    quaternion = np.asarray(quaternion, dtype=float)
    if position.shape[-1:] != (3,):
        raise ValueError(f"position must have shape (..., 3), got {position.shape}")
    if quaternion.shape[-1:] != (4,):
        raise ValueError(f"quaternion must have shape (..., 4) as (w, x, y, z), got "
                         f"{quaternion.shape}")
    if position.shape[:-1] != quaternion.shape[:-1]:
        raise ValueError(f"position {position.shape} and quaternion {quaternion.shape} "
                         "must share their leading (batch) shape")
    if not (np.all(np.isfinite(position)) and np.all(np.isfinite(quaternion))):
        raise ValueError("position and quaternion must be finite (got NaN or inf)")
    norm = np.linalg.norm(quaternion, axis=-1)
    if np.any(np.abs(norm - 1.0) > QUATERNION_NORM_TOLERANCE):
        worst = norm.flat[np.argmax(np.abs(norm - 1.0))]
        raise ValueError(f"quaternion must be unit (|q| = 1 within "
                         f"{QUATERNION_NORM_TOLERANCE}), got |q| = {worst:.9g}")
    return position, quaternion


def _arms(geometry: GspGeometry, position: ArrayLike, quaternion: ArrayLike
          ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The validated position (..., 3) and the arms p_PoBi_B = R_BP p_PoBi_P (..., 6, 3)."""
    position, quaternion = _as_pose_arrays(position, quaternion)
    return position, np.einsum("...ij,kj->...ki", rotation_matrix(quaternion),
                               geometry.platform_points)


def leg_vectors(geometry: GspGeometry, position: ArrayLike, quaternion: ArrayLike
                ) -> np.ndarray:
    """The leg vectors l_i = p_BoPo_B + R_BP p_PoBi_P - p_BoAi_B of pose(s).

    Args:
        geometry: the platform.
        position: p_BoPo_B (..., 3) (m).
        quaternion: R_BP as unit quaternions (..., 4), w-x-y-z.

    Returns:
        l (..., 6, 3) (m), in the base frame.

    Raises:
        ValueError: wrong shapes, NaN or inf, or a quaternion that is not unit.
    """
    position, p_PoBi_B = _arms(geometry, position, quaternion)
    return position[..., None, :] + p_PoBi_B - geometry.base_points


def inverse_kinematics(geometry: GspGeometry, position: ArrayLike, quaternion: ArrayLike
                       ) -> np.ndarray:
    """The leg lengths of pose(s).

    Args:
        geometry: the platform.
        position: p_BoPo_B (..., 3) (m).
        quaternion: R_BP as unit quaternions (..., 4), w-x-y-z.

    Returns:
        r (..., 6) (m).

    Raises:
        ValueError: wrong shapes, NaN or inf, or a quaternion that is not unit.
    """
    return np.linalg.norm(leg_vectors(geometry, position, quaternion), axis=-1)


def dual_quaternion(position: ArrayLike, quaternion: ArrayLike) -> np.ndarray:
    """The dual quaternion rho = [zeta; eta] of pose(s), eta = 1/2 (0, p) ⊗ zeta.

    Args:
        position: p (..., 3) (m).
        quaternion: zeta (..., 4), unit, w-x-y-z.

    Returns:
        rho (..., 8).

    Raises:
        ValueError: wrong shapes, NaN or inf, or a quaternion that is not unit.
    """
    position, quaternion = _as_pose_arrays(position, quaternion)
    p_hat = np.concatenate([np.zeros(position.shape[:-1] + (1,)), position], axis=-1)
    return np.concatenate([quaternion, 0.5 * quaternion_multiply(p_hat, quaternion)], axis=-1)


def pose_from_dual_quaternion(rho: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """The pose(s) of dual quaternion(s); zeta is normalised first.

    Args:
        rho: (..., 8).

    Returns:
        (position (..., 3), unit quaternion (..., 4) with w >= 0).
    """
    rho = np.asarray(rho, dtype=float)
    norm = np.linalg.norm(rho[..., :4], axis=-1, keepdims=True)
    zeta = rho[..., :4] / norm
    eta = rho[..., 4:] / norm
    position = 2.0 * quaternion_multiply(eta, quaternion_conjugate(zeta))[..., 1:]
    sign = np.where(zeta[..., :1] < 0, -1.0, 1.0)
    return position, zeta * sign


def rpy_quaternion(roll: ArrayLike, pitch: ArrayLike, yaw: ArrayLike) -> np.ndarray:
    """The quaternion of Rz(yaw) Ry(pitch) Rx(roll), batched.

    Args:
        roll: rotation about x (rad), any shape broadcast with the others.
        pitch: rotation about y (rad).
        yaw: rotation about z (rad).

    Returns:
        Unit quaternions (..., 4), w-x-y-z.
    """
    roll, pitch, yaw = np.broadcast_arrays(*(np.asarray(a, dtype=float) for a in
                                             (roll, pitch, yaw)))
    zeros = np.zeros_like(roll)
    qx = quaternion_from_rotation_vector(np.stack([roll, zeros, zeros], -1))
    qy = quaternion_from_rotation_vector(np.stack([zeros, pitch, zeros], -1))
    qz = quaternion_from_rotation_vector(np.stack([zeros, zeros, yaw], -1))
    return quaternion_multiply(qz, quaternion_multiply(qy, qx))


def leg_jacobian(geometry: GspGeometry, position: ArrayLike, quaternion: ArrayLike
                 ) -> np.ndarray:
    """The leg Jacobian J of pose(s): r_dot = J [v_BPo_B; w_BP_B].

    Rows [u_iᵀ, (R_BP b_i × u_i)ᵀ], u_i the unit leg vector (``gsp_drake.jacobian``).

    Args:
        geometry: the platform.
        position: p_BoPo_B (..., 3) (m).
        quaternion: R_BP as unit quaternions (..., 4), w-x-y-z.

    Returns:
        J (..., 6, 6).

    Raises:
        ValueError: wrong shapes, NaN or inf, or a quaternion that is not unit.
    """
    return leg_jacobians(*_arms(geometry, position, quaternion), geometry.base_points)[0]
