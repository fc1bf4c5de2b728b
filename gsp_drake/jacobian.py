"""The leg Jacobian of a 6-6 platform, written once for every part that needs it.

J maps the platform twist [v_BPo_B; ω_BP_B] to the leg rates ṙ: row i is [u_iᵀ, (ρ_i × u_i)ᵀ],
u_i = l_i / |l_i| the unit vector of leg l_i = p + ρ_i - a_i, p = p_BoPo_B, a_i = p_BoAi_B and
ρ_i = R_BP p_PoBi_P the platform joint's arm about the platform origin (in B). Compiled
(numba), so the loop's kernels (the FK condition number, the compiled leg-space model) call the
same code as the vectorised design figures; rotating the joints into arms stays with each
caller (numpy for batches, written out in the kernels).
"""

import math

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray


@njit(cache=True, error_model="numpy")
def leg_jacobian_rows(position: NDArray[np.float64], arms: NDArray[np.float64],
                      base: NDArray[np.float64], J: NDArray[np.float64],
                      lengths: NDArray[np.float64]) -> None:
    """One pose: writes the leg Jacobian into J[:, :6] (J (6, >= 6)) and the leg lengths |l_i|
    into lengths (6,), from the platform origin p (3,), the arms ρ (6, 3) and the base joints
    a (6, 3). A zero-length leg gives non-finite rows (the caller checks ``lengths``)."""
    for i in range(6):
        l0 = position[0] + arms[i, 0] - base[i, 0]
        l1 = position[1] + arms[i, 1] - base[i, 1]
        l2 = position[2] + arms[i, 2] - base[i, 2]
        length = math.sqrt(l0 * l0 + l1 * l1 + l2 * l2)
        lengths[i] = length
        u0, u1, u2 = l0 / length, l1 / length, l2 / length
        b0, b1, b2 = arms[i, 0], arms[i, 1], arms[i, 2]
        J[i, 0] = u0
        J[i, 1] = u1
        J[i, 2] = u2
        J[i, 3] = b1 * u2 - b2 * u1
        J[i, 4] = b2 * u0 - b0 * u2
        J[i, 5] = b0 * u1 - b1 * u0


@njit(cache=True, error_model="numpy")
def _leg_jacobians_into(positions: NDArray[np.float64], arms: NDArray[np.float64],
                        base: NDArray[np.float64], J: NDArray[np.float64],
                        lengths: NDArray[np.float64]) -> None:
    for n in range(positions.shape[0]):
        leg_jacobian_rows(positions[n], arms[n], base, J[n], lengths[n])


def leg_jacobians(positions: ArrayLike, arms: ArrayLike,
                  base: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Batched ``leg_jacobian_rows``: platform origins (..., 3) and arms (..., 6, 3) of the
    same batch shape, base joints (6, 3) -> (J (..., 6, 6), leg lengths (..., 6))."""
    positions = np.asarray(positions, dtype=float)
    arms = np.asarray(arms, dtype=float)
    base = np.ascontiguousarray(base, dtype=float)
    if positions.shape[-1:] != (3,) or arms.shape != positions.shape[:-1] + (6, 3):
        raise ValueError(f"positions (..., 3) and arms (..., 6, 3) must share their batch "
                         f"shape, got {positions.shape} and {arms.shape}")
    if base.shape != (6, 3):
        raise ValueError(f"base must have shape (6, 3), got {base.shape}")
    batch = positions.shape[:-1]
    flat_positions = np.ascontiguousarray(positions).reshape(-1, 3)
    flat_arms = np.ascontiguousarray(arms).reshape(-1, 6, 3)
    J = np.empty((len(flat_positions), 6, 6))
    lengths = np.empty((len(flat_positions), 6))
    _leg_jacobians_into(flat_positions, flat_arms, base, J, lengths)
    return J.reshape(batch + (6, 6)), lengths.reshape(batch + (6,))
