"""Design figures of a platform (any ``GspGeometry``): what it can reach, where it is weak or
singular, what forces and stiffness it offers. Vectorised over poses (numpy, and the leg
Jacobian's compiled batch), so a million poses take about a second.

Poses are p_BoPo_B and unit quaternions (w, x, y, z) of R_BP, as in ``poses``. The leg
Jacobian J maps [v_BPo_B; ω_BP_B] to ṙ (rows [u_iᵀ, (R b_i × u_i)ᵀ]).
"""

import dataclasses

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import minimize

from gsp_drake.geometry import GspGeometry, min_leg_distances
from gsp_drake.jacobian import leg_jacobians
from gsp_drake.kinematics.poses import rpy_quaternion
from gsp_drake.kinematics.rotations import (
    quaternion_from_rotation_vector,
    quaternion_multiply,
    rotation_matrix,
)

_Array = NDArray[np.float64]

SINGULAR_CONDITION = 1e3  # a condition number above this marks the singularity loci
# numpy's eigvalsh is accurate to a few ε·λ_max: an eigenvalue of a positive semi-definite
# matrix within this fraction of the largest is round-off, not a figure. For a stiffness
# Jᵀ k J, λ_min / λ_max = 1/κ(J)²: a clamp means κ > 3e4, beyond any home pose GspGeometry
# accepts (HOME_CONDITION_LIMIT).
ROUND_OFF_RELATIVE = 1e-9
# The condition number the nearest-singular-pose search must reach to have found one.
SINGULAR_SEARCH_CONDITION = 1e8


@dataclasses.dataclass
class PoseKinematics:
    """Leg lengths r (N, 6), unit leg vectors u (N, 6, 3), the platform joints' positions
    relative to the platform origin ρ = R b (N, 6, 3) and the leg Jacobian J (N, 6, 6)
    (``gsp_drake.jacobian``; u is a view of its first three columns)."""

    lengths: np.ndarray
    directions: np.ndarray
    arms: np.ndarray
    jacobian: np.ndarray


def pose_kinematics(geometry: GspGeometry, positions: ArrayLike, quaternions: ArrayLike
                    ) -> PoseKinematics:
    """IK and the leg Jacobian of N poses in one vectorised pass."""
    positions = np.asarray(positions, float).reshape(-1, 3)
    R = rotation_matrix(np.asarray(quaternions, float).reshape(-1, 4))
    arms = np.einsum("nij,kj->nki", R, geometry.platform_points)
    jacobian, lengths = leg_jacobians(positions, arms, geometry.base_points)
    return PoseKinematics(lengths, jacobian[..., :3], arms, jacobian)


def joint_deflections_deg(geometry: GspGeometry, kinematics: PoseKinematics,
                          quaternions: ArrayLike) -> tuple[_Array, _Array]:
    """(universal, ball) deflections (N, 6), deg: the angle between each leg and its home
    direction, at the base (in the base frame) and at the platform (in the platform frame)."""
    home_legs = geometry.home_position + geometry.platform_points - geometry.base_points
    home = home_legs / np.linalg.norm(home_legs, axis=1, keepdims=True)
    universal = np.degrees(np.arccos(np.clip(np.einsum("nki,ki->nk", kinematics.directions,
                                                       home), -1, 1)))
    R = rotation_matrix(np.asarray(quaternions, float).reshape(-1, 4))
    in_platform = np.einsum("nji,nkj->nki", R, kinematics.directions)
    ball = np.degrees(np.arccos(np.clip(np.einsum("nki,ki->nk", in_platform, home), -1, 1)))
    return universal, ball


def _segment_distances(geometry: GspGeometry, kinematics: PoseKinematics,
                       positions: ArrayLike) -> _Array:
    """The smallest distance between any two legs' axes (segments A_i B_i), (N,)."""
    b = np.asarray(positions, float).reshape(-1, 1, 3) + kinematics.arms
    return min_leg_distances(geometry.base_points, b)


def reachable(geometry: GspGeometry, positions: ArrayLike, quaternions: ArrayLike
              ) -> NDArray[np.bool_]:
    """Which poses the platform can take (bool (N,)): every leg within its stroke and, where
    the geometry sets them, the joint deflection limits and the minimum leg distance."""
    kinematics = pose_kinematics(geometry, positions, quaternions)
    low, high = geometry.stroke_limits
    ok = np.all((kinematics.lengths >= low) & (kinematics.lengths <= high), axis=1)
    if geometry.max_universal_angle_deg is not None or geometry.max_ball_angle_deg is not None:
        universal, ball = joint_deflections_deg(geometry, kinematics, quaternions)
        if geometry.max_universal_angle_deg is not None:
            ok &= np.all(universal <= geometry.max_universal_angle_deg, axis=1)
        if geometry.max_ball_angle_deg is not None:
            ok &= np.all(ball <= geometry.max_ball_angle_deg, axis=1)
    if geometry.min_leg_distance is not None:
        ok &= _segment_distances(geometry, kinematics, positions) >= geometry.min_leg_distance
    return ok


def condition_numbers(jacobian: _Array) -> _Array:
    """2-norm condition numbers of J (N, 6, 6); inf where singular."""
    sigma = np.linalg.svd(jacobian, compute_uv=False)
    with np.errstate(divide="ignore"):
        return np.where(sigma[:, -1] > 0, sigma[:, 0] / sigma[:, -1], np.inf)


def numerically_singular(jacobian: _Array) -> NDArray[np.bool_]:
    """Which J (N, 6, 6) are singular to working precision (bool (N,)): σ_min <= 6 ε σ_max,
    numpy's rank tolerance; their inverse is round-off."""
    sigma = np.linalg.svd(jacobian, compute_uv=False)
    return sigma[:, -1] <= sigma[:, 0] * sigma.shape[-1] * np.finfo(float).eps


def _unit_vectors(count: int, rng: np.random.Generator) -> _Array:
    d = rng.normal(size=(count, 3))
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def force_capacities(jacobian: ArrayLike, max_leg_force: float,
                     directions: ArrayLike | None = None) -> tuple[_Array, _Array]:
    """(force N, moment N m) each pose (N,) can hold in every direction: with leg forces f,
    the platform wrench is Jᵀ f, so a wrench w needs f = J⁻ᵀ w; the largest pure force (moment)
    of magnitude α in direction d with every |f_i| <= f_max is f_max / max_i |J⁻ᵀ [d; 0]|_i,
    and the capacity is its minimum over directions (``directions`` (M, 3), default 2000
    random ones). A pose singular to working precision (``numerically_singular``) holds no
    wrench in some direction: 0.0 there, not an inverse made of round-off."""
    directions = _unit_vectors(2000, np.random.default_rng(0)) if directions is None else \
        np.asarray(directions, float)
    jacobian = np.asarray(jacobian, float)
    regular = ~numerically_singular(jacobian)
    force, moment = np.zeros(len(jacobian)), np.zeros(len(jacobian))
    inverse_transpose = np.linalg.inv(jacobian[regular]).transpose(0, 2, 1)  # (N, 6, 6)
    per_leg = np.einsum("nij,mj->nmi", inverse_transpose[:, :, :3], directions)
    force[regular] = max_leg_force / np.abs(per_leg).max(axis=2).max(axis=1)
    per_leg = np.einsum("nij,mj->nmi", inverse_transpose[:, :, 3:], directions)
    moment[regular] = max_leg_force / np.abs(per_leg).max(axis=2).max(axis=1)
    return force, moment


def psd_eigenvalues(matrices: ArrayLike, round_off: float = ROUND_OFF_RELATIVE
                    ) -> tuple[_Array, NDArray[np.bool_]]:
    """Eigenvalues (N, n), ascending, of symmetric positive semi-definite matrices (N, n, n)
    (such as the platform stiffness Jᵀ k J), and which matrices had one clamped (bool (N,)).

    An eigenvalue with |λ| <= ``round_off`` · λ_max is round-off (eigvalsh is accurate to a
    few ε·λ_max: a singular J gives λ_min = -3.5e-10 next to λ_max = 3e6): it is set to 0.0
    and its matrix flagged. One below -``round_off`` · λ_max cannot come from a positive
    semi-definite matrix: ValueError (for Jᵀ k J, a bug)."""
    matrices = np.asarray(matrices, float)
    if matrices.ndim == 2:
        matrices = matrices[None]
    if matrices.ndim != 3 or matrices.shape[1] != matrices.shape[2]:
        raise ValueError(f"matrices must have shape (N, n, n), got {matrices.shape}")
    values = np.linalg.eigvalsh(matrices)
    tolerance = round_off * np.maximum(values[:, -1:], 0.0)
    negative = np.flatnonzero(np.any(values < -tolerance, axis=1))
    if negative.size:
        k = negative[0]
        raise ValueError(f"matrix {k} is not positive semi-definite: eigenvalue "
                         f"{values[k, 0]:.3g} next to a largest of {values[k, -1]:.3g} "
                         f"(round-off allows down to -{round_off:g} x the largest)")
    small = np.abs(values) <= tolerance
    return np.where(small, 0.0, values), np.any(small, axis=1)


def stiffness_matrices(jacobian: _Array, leg_stiffness: float | ArrayLike) -> _Array:
    """The platform stiffness Jᵀ k J (N, 6, 6), k the leg stiffness (N/m)."""
    return leg_stiffness * np.einsum("nki,nkj->nij", jacobian, jacobian)


def stiffness_min_eigenvalues(jacobian: _Array, leg_stiffness: float | ArrayLike
                              ) -> _Array:
    """Smallest eigenvalue of the platform stiffness Jᵀ k J (N,), k the leg stiffness (N/m);
    0.0 where it is within round-off of zero (``psd_eigenvalues``)."""
    return psd_eigenvalues(stiffness_matrices(jacobian, leg_stiffness))[0][:, 0]


@dataclasses.dataclass
class SingularPose:
    """What ``nearest_singular_pose`` found: the pose, how far from the start, its
    condition number and whether the search succeeded."""

    position: np.ndarray
    quaternion: np.ndarray
    distance: float  # |Δp| (m) + |Δθ| (rad) from the start
    condition_number: float
    converged: bool  # SLSQP succeeded and reached SINGULAR_SEARCH_CONDITION


def nearest_singular_pose(geometry: GspGeometry, position: ArrayLike, quaternion: ArrayLike
                          ) -> SingularPose:
    """The singular pose (σ_min(J) = 0) nearest to the given one in |Δp|² + |Δθ|² (a local
    search, SLSQP from the given pose). The constraint is σ_min signed by det J, smooth where
    J turns singular; σ_min itself has a kink there (|·|-like), on which SLSQP's steps stall
    and whether it converges hangs on the last bits of J."""
    position = np.asarray(position, float)
    quaternion = np.asarray(quaternion, float)

    def pose(x: _Array) -> tuple[_Array, _Array]:
        q = quaternion_multiply(quaternion_from_rotation_vector(x[3:]), quaternion)
        return position + x[:3], q

    def signed_sigma_min(x: _Array) -> float:
        p, q = pose(x)
        J = pose_kinematics(geometry, p, q).jacobian[0]
        return np.sign(np.linalg.det(J)) * np.linalg.svd(J, compute_uv=False)[-1]

    scale = np.linalg.svd(pose_kinematics(geometry, position, quaternion).jacobian[0],
                          compute_uv=False)[0]
    result = minimize(lambda x: x @ x, np.full(6, 1e-3), method="SLSQP",
                      constraints=[{"type": "eq",
                                    "fun": lambda x: signed_sigma_min(x) / scale}],
                      options={"maxiter": 200, "ftol": 1e-12})
    p, q = pose(result.x)
    J = pose_kinematics(geometry, p, q).jacobian
    condition = float(condition_numbers(J)[0])
    return SingularPose(p, q, float(np.linalg.norm(result.x[:3]) +
                                    np.linalg.norm(result.x[3:])), condition,
                        bool(result.success) and condition >= SINGULAR_SEARCH_CONDITION)


@dataclasses.dataclass
class WorkspaceGrid:
    """A grid of poses about the home pose and which are reachable."""

    axes: list[np.ndarray]  # the grid values of each axis
    reachable: np.ndarray  # bool, one axis per grid axis
    cell_volume: float


def translation_grid(geometry: GspGeometry, half_extent: float = 0.6, points: int = 61
                     ) -> WorkspaceGrid:
    """Translations about the home position at the home orientation (m)."""
    axes = [np.linspace(-half_extent, half_extent, points)] * 3
    tx, ty, tz = np.meshgrid(*axes, indexing="ij")
    positions = geometry.home_position + np.stack([tx, ty, tz], -1).reshape(-1, 3)
    quaternions = np.broadcast_to(geometry.home_quaternion, (len(positions), 4))
    mask = reachable(geometry, positions, quaternions).reshape(tx.shape)
    step = axes[0][1] - axes[0][0]
    return WorkspaceGrid(axes, mask, step ** 3)


def orientation_grid(geometry: GspGeometry, max_angle_deg: float = 60.0, points: int = 41
                     ) -> WorkspaceGrid:
    """Roll, pitch, yaw (rad) at the home position."""
    axes = [np.radians(np.linspace(-max_angle_deg, max_angle_deg, points))] * 3
    roll, pitch, yaw = np.meshgrid(*axes, indexing="ij")
    quaternions = rpy_quaternion(roll.ravel(), pitch.ravel(), yaw.ravel())
    positions = np.broadcast_to(geometry.home_position, (len(quaternions), 3))
    mask = reachable(geometry, positions, quaternions).reshape(roll.shape)
    step = axes[0][1] - axes[0][0]
    return WorkspaceGrid(axes, mask, step ** 3)


def largest_sphere_radius(grid: WorkspaceGrid) -> float:
    """The radius about the grid's centre (home) within which every grid point is reachable
    (to the grid's resolution; the grid's half extent if all of it is)."""
    t = np.stack(np.meshgrid(*grid.axes, indexing="ij"), -1)
    distance = np.linalg.norm(t, axis=-1)
    outside = distance[~grid.reachable]
    return float(outside.min()) if outside.size else float(grid.axes[0][-1])


def largest_box_half_widths(grid: WorkspaceGrid) -> list[float]:
    """Half-widths of an axis-aligned box about the centre with every grid point in it
    reachable: from the cube inside the largest sphere, each axis grown in turn by one cell
    while the box stays reachable."""
    n = len(grid.axes[0])
    centre = n // 2
    half = [0, 0, 0]
    radius = largest_sphere_radius(grid)
    step = grid.axes[0][1] - grid.axes[0][0]
    start = int(radius / np.sqrt(3) / step)
    half = [start] * 3

    def box_ok(h: list[int]) -> bool:
        slices = tuple(slice(centre - k, centre + k + 1) for k in h)
        return bool(np.all(grid.reachable[slices]))

    if not box_ok(half):
        half = [0, 0, 0]
    grown = True
    while grown:
        grown = False
        for axis in range(3):
            trial = list(half)
            trial[axis] += 1
            if centre + trial[axis] < n and box_ok(trial):
                half, grown = trial, True
    return [float(k * step) for k in half]
