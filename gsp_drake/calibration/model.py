"""Kinematic calibration: the real joint centres and leg-reading offsets of a built platform,
identified from poses measured by an external instrument (a laser tracker) together with the
legs' readings.

**The model** (42 parameters, 7 per leg i, in this order): the base joint centre
a_i = p_BoAi_B (3), the platform joint centre b_i = p_PoBi_P (3) and the leg-reading offset
δ_i (1; true length = reading + δ_i). Measurement k is the pose (p_k, R_k) of the platform frame
P in the base frame B and the six readings ρ_ik. The residual of leg i at pose k is

    e_ik(θ) = |p_k + R_k b_i - a_i| - (ρ_ik + δ_i),

and its identification Jacobian, with u_ik the unit leg vector,

    ∂e_ik/∂a_i = -u_ikᵀ,   ∂e_ik/∂b_i = (R_kᵀ u_ik)ᵀ,   ∂e_ik/∂δ_i = -1.

Leg i's residuals depend on its own 7 parameters only: the (unweighted) Jacobian is block
diagonal, six K x 7 blocks, and its singular values are the union of the blocks'.

**The gauge.** The instrument measures P in B, so B and P are fixed by the data: no rigid motion
of the whole model is free, and a_i, b_i are absolute. What the residuals cannot see, per leg:

- a common translation of the joint pair (a_i += d, b_i += R̄ᵀ d, R̄ the poses' mean
  orientation) changes leg vector k by (R_k R̄ᵀ - I) d: exactly nothing when every pose has the
  same orientation (3 free directions per leg), first order in the poses' rotation otherwise;
- along the leg, moving a joint and the offset together ((a_i, δ_i) += (-s ū, s) or
  (b_i, δ_i) += (s ū_P, s), ū the leg's mean direction) changes e_ik by s (1 - u_ik·ū),
  second order in the leg's swing about its mean direction: the offset is told from the joint
  positions along the leg only by how much the legs swing.

With poses that rotate the platform and swing the legs, all 42 are identifiable. Which are is
decided numerically: the SVD of the Jacobian at the solution, a direction counting as
unidentifiable when its singular value is below ``RELATIVE_SINGULAR_TOLERANCE`` times the
largest. Those directions are named (``Direction.sentence``), kept at their nominal values (the
fit moves only in the identifiable subspace), and reported; never fitted silently.

**Noise** (``NoiseModel``): the instrument's position (m, per axis) and orientation (rad, per
axis, a small rotation in B) errors and the readings' errors, independent. A pose error moves
residual k by J_k [δp; δφ] (J_k the leg Jacobian, rows [u_ik, (R_k b_i) x u_ik]), so the
residuals of pose k have the covariance Σ_k = J_k diag(σ_p² I, σ_φ² I) J_kᵀ + σ_ρ² I, and the fit
minimises the whitened residuals (L_k⁻¹ e_k, Σ_k = L_k L_kᵀ). The parameter covariance is
s² (Jᵀ Σ⁻¹ J)⁺ on the identifiable subspace, s² the whitened residuals' variance factor (1 when
the noise model is right).

**Pose planning** maximises Borm & Menq's observability index O1 = (σ_1 ⋯ σ_42)^(1/42) / √N
over N reachable poses (a D-optimal design: for fixed N, O1 grows with det(JᵀJ)), by a greedy
start and Fedorov exchanges over candidates drawn from the workspace.
"""

import contextlib
import dataclasses
from typing import Any

import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike

from gsp_drake.geometry import GspGeometry
from gsp_drake.jacobian import leg_jacobians
from gsp_drake.kinematics.forward import ForwardKinematics
from gsp_drake.kinematics.poses import dual_quaternion
from gsp_drake.kinematics.rotations import (
    quaternion_from_rotation_vector,
    quaternion_multiply,
    rotation_angle_between,
    rotation_matrix,
)

PARAMETERS_PER_LEG = 7
PARAMETER_COUNT = 6 * PARAMETERS_PER_LEG
# Each leg's 7 parameters need 7 poses, and one more for residuals to judge the fit by.
MIN_POSES = PARAMETERS_PER_LEG + 1
# A direction of the parameters whose singular value is below this fraction of the largest is
# unidentifiable: a metre along it changes the residuals 10⁴ times less than a metre along the
# best-determined combination, so the data pin it down only to ~10³-10⁴ times their noise
# (centimetres for a 10 µm tracker), and noise-free data of poses at one orientation give
# 1e-18 there. Table 1 over its ±8 cm, ±8° workspace has its weakest direction at 4e-4, planned
# poses at ~5e-3; poses rotating less than ~0.5° fall below for the joint pairs' common
# translations along the legs, poses translating less than ~5 cm without rotating for the
# offsets along the legs (30 random poses, measured).
RELATIVE_SINGULAR_TOLERANCE = 1e-4
# LM stops when a step moves no parameter by more than this (m).
STEP_TOLERANCE = 1e-13
# ... or when the step promises to lower the cost by less than this fraction of it: with
# whitened residuals (cost ~ their count) such a step moves θ by ~1e-6 of its standard
# deviation, and the cost's round-off (~1e-15 of it) no longer tells it: without this test LM
# raises its damping ~10 times over such steps before the step test ends it (a 30-pose fit
# made 18 iterations instead of 6, its second pass ending with 9 rejected 1e-11 m steps).
REDUCTION_TOLERANCE = 1e-13


def parameter_names() -> list[str]:
    """The 42 parameters' names, in ``parameters_of`` order."""
    names = []
    for i in range(1, 7):
        names += [f"base point {i} {axis}" for axis in "xyz"]
        names += [f"platform point {i} {axis}" for axis in "xyz"]
        names.append(f"leg {i} offset")
    return names


def parameters_of(geometry: GspGeometry) -> np.ndarray:
    """θ (42,): per leg a_i (3), b_i (3), δ_i (1), metres."""
    return np.column_stack([geometry.base_points, geometry.platform_points,
                            geometry.leg_reading_offsets]).ravel()


def _unpack(theta: ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    t = np.asarray(theta, float).reshape(6, PARAMETERS_PER_LEG)
    return t[:, :3], t[:, 3:6], t[:, 6]


def geometry_with(nominal: GspGeometry, theta: ArrayLike) -> GspGeometry:
    """``nominal`` with its joint centres and leg-reading offsets from θ (the rest kept)."""
    a, b, offsets = _unpack(theta)
    return dataclasses.replace(nominal, base_points=a, platform_points=b,
                               leg_reading_offsets=offsets)


@dataclasses.dataclass(frozen=True)
class Measurements:
    """K measured poses (positions (K, 3) m, unit quaternions (K, 4) w-x-y-z of R_BP) and the
    leg readings (K, 6) m taken at them; ``times`` (K,) as recorded (s)."""

    positions: np.ndarray
    quaternions: np.ndarray
    readings: np.ndarray
    # (K,) s. Any: None is taken (0, 1, 2, ...), and __post_init__ always leaves an array.
    times: Any = None

    def __post_init__(self) -> None:
        p = np.array(self.positions, float).reshape(-1, 3)
        count = len(p)
        q = np.array(self.quaternions, float).reshape(count, 4)
        r = np.array(self.readings, float).reshape(count, 6)
        t = np.arange(count, dtype=float) if self.times is None else \
            np.array(self.times, float).reshape(count)
        for name, value in (("positions", p), ("quaternions", q), ("readings", r),
                            ("times", t)):
            if not np.all(np.isfinite(value)):
                raise ValueError(f"Measurements.{name} must be finite (got NaN or inf)")
            value.setflags(write=False)
            object.__setattr__(self, name, value)

    def __len__(self) -> int:
        return len(self.positions)

    def subset(self, index: np.ndarray | slice | list[int]) -> "Measurements":
        """The measurements at ``index`` (an index array, a mask or a slice)."""
        return Measurements(self.positions[index], self.quaternions[index],
                            self.readings[index], self.times[index])


def _leg_kinematics_at(theta: ArrayLike, positions: np.ndarray, R: np.ndarray
                      ) -> tuple[np.ndarray, np.ndarray]:
    """Lengths (K, 6) and the leg Jacobian J (K, 6, 6) under θ at the poses (positions (K, 3),
    rotation matrices R (K, 3, 3) already formed: the fit reuses them at every step)."""
    a, b, _ = _unpack(theta)
    arms = np.einsum("kij,nj->kni", R, b)
    J, lengths = leg_jacobians(positions, arms, a)
    return lengths, J


def _leg_kinematics(theta: ArrayLike, positions: ArrayLike, quaternions: ArrayLike
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """R (K, 3, 3), lengths (K, 6) and the leg Jacobian J (K, 6, 6) under θ (its first three
    columns are the unit legs u)."""
    R = rotation_matrix(np.asarray(quaternions, float).reshape(-1, 4))
    lengths, J = _leg_kinematics_at(theta, np.asarray(positions, float).reshape(-1, 3), R)
    return R, lengths, J


def predicted_readings(theta: ArrayLike, positions: ArrayLike, quaternions: ArrayLike
                      ) -> np.ndarray:
    """The readings (K, 6) the platform θ gives at the poses: true length - δ_i."""
    _, lengths, _ = _leg_kinematics(theta, positions, quaternions)
    return lengths - _unpack(theta)[2]


def residuals(theta: ArrayLike, measurements: Measurements) -> np.ndarray:
    """e (K, 6) = |p + R b_i - a_i| - (reading + δ_i), m."""
    return predicted_readings(theta, measurements.positions, measurements.quaternions) - \
        measurements.readings


def identification_jacobian(theta: ArrayLike, positions: ArrayLike, quaternions: ArrayLike
                           ) -> np.ndarray:
    """∂e/∂θ (K, 6, 42): row (k, i) is -u_ikᵀ, (R_kᵀ u_ik)ᵀ, -1 in leg i's 7 columns."""
    R, _, J = _leg_kinematics(theta, positions, quaternions)
    return _jacobian_of(R, J)


def _jacobian_of(R: np.ndarray, J: np.ndarray) -> np.ndarray:
    """``identification_jacobian`` (K, 6, 42) from the poses' R (K, 3, 3) and the leg
    Jacobian J (K, 6, 6) there."""
    rows = _leg_rows_of(R, J)
    count = len(rows)
    G = np.zeros((count, 6, 6, PARAMETERS_PER_LEG))
    legs = np.arange(6)
    G[:, legs, legs] = rows
    return G.reshape(count, 6, PARAMETER_COUNT)


def _leg_rows_of(R: np.ndarray, J: np.ndarray) -> np.ndarray:
    """The nonzero entries (K, 6, 7) of the identification Jacobian: per pose and leg i,
    -u_ikᵀ, (R_kᵀ u_ik)ᵀ, -1 (its entries in leg i's 7 columns)."""
    u = J[..., :3]
    rows = np.empty(u.shape[:2] + (PARAMETERS_PER_LEG,))
    rows[..., :3] = -u
    rows[..., 3:6] = np.einsum("kji,knj->kni", R, u)
    rows[..., 6] = -1.0
    return rows


def pose_jacobian(theta: ArrayLike, positions: ArrayLike, quaternions: ArrayLike) -> np.ndarray:
    """∂e/∂[p; φ] (K, 6, 6), φ a small rotation of the pose in B: the leg Jacobian, rows
    [u_ik, (R_k b_i) x u_ik]."""
    return _leg_kinematics(theta, positions, quaternions)[2]


@dataclasses.dataclass(frozen=True)
class NoiseModel:
    """Independent Gaussian errors: the instrument's position (m, per axis) and orientation
    (rad, per axis, a small rotation in B), and each leg reading (m)."""

    position_std: float = 0.0
    orientation_std: float = 0.0
    reading_std: float = 0.0

    def __post_init__(self) -> None:
        for field in dataclasses.fields(self):
            value = getattr(self, field.name)
            if not (np.isfinite(value) and value >= 0):
                raise ValueError(f"NoiseModel.{field.name} must be finite and >= 0, got "
                                 f"{value!r}")
        if not (self.reading_std > 0 or (self.position_std > 0 and self.orientation_std > 0)):
            raise ValueError("a noise model needs reading_std > 0, or both position_std and "
                             "orientation_std > 0 (else some residual combination has no "
                             f"noise): got {self}")

    @staticmethod
    def default_orientation_std(position_std: float, geometry: GspGeometry) -> float:
        """The orientation error (rad) of an instrument whose position error is
        ``position_std``: position_std / the platform joints' RMS radius (0.5 m for Table 1),
        the error that moves the joints as much as the position error does."""
        radius = float(np.sqrt(np.mean(np.sum(geometry.platform_points ** 2, axis=1))))
        return position_std / radius

    def residual_covariances(self, theta: ArrayLike, positions: ArrayLike, quaternions: ArrayLike
                             ) -> np.ndarray:
        """Σ_k (K, 6, 6) of each pose's six residuals. Without reading errors, a floor of
        (1e-6 position_std)² on the readings keeps Σ_k invertible at a singular pose."""
        return self._covariances_of(pose_jacobian(theta, positions, quaternions))

    def _covariances_of(self, J: np.ndarray) -> np.ndarray:
        """``residual_covariances`` from the pose Jacobian J (K, 6, 6)."""
        S = np.concatenate([np.full(3, self.position_std ** 2),
                            np.full(3, self.orientation_std ** 2)])
        reading = max(self.reading_std, 1e-6 * self.position_std)
        return np.einsum("kia,a,kja->kij", J, S, J) + reading ** 2 * np.eye(6)

    def whitening(self, theta: ArrayLike, positions: ArrayLike, quaternions: ArrayLike
                 ) -> np.ndarray:
        """W_k (K, 6, 6) = L_k⁻¹ with Σ_k = L_k L_kᵀ: W_k e_k has unit covariance."""
        return self._whitening_of(pose_jacobian(theta, positions, quaternions))

    def _whitening_of(self, J: np.ndarray) -> np.ndarray:
        """``whitening`` from the pose Jacobian J (K, 6, 6)."""
        return np.linalg.inv(np.linalg.cholesky(self._covariances_of(J)))

    def perturb(self, positions: ArrayLike, quaternions: ArrayLike, readings: ArrayLike,
                rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Measured (positions, quaternions, readings) of true ones, with these errors."""
        positions = np.asarray(positions, float)
        readings = np.asarray(readings, float)
        rotation = rng.normal(scale=self.orientation_std, size=positions.shape)
        measured_q = quaternion_multiply(quaternion_from_rotation_vector(rotation),
                                         np.asarray(quaternions, float))
        return (positions + rng.normal(scale=self.position_std, size=positions.shape),
                measured_q / np.linalg.norm(measured_q, axis=1, keepdims=True),
                readings + rng.normal(scale=self.reading_std, size=readings.shape))


@dataclasses.dataclass
class Direction:
    """A direction of leg ``leg``'s 7 parameters (``vector`` (42,), unit) with its singular
    value relative to the largest, and what it is in words."""

    leg: int  # 1-6
    vector: np.ndarray
    relative_singular_value: float
    sentence: str
    standard_deviation: float = float("nan")  # m, of the combination (identifiable ones)


@dataclasses.dataclass
class Identifiability:
    """The SVD of the identification Jacobian (unweighted: metres per metre)."""

    singular_values: np.ndarray  # (42,), descending
    condition_number: float  # σ_max / σ_min over all 42 (inf when some are zero)
    identifiable_condition_number: float  # σ_max / σ_min over the identifiable ones
    observability_index: float  # Borm & Menq's O1 over all 42
    identifiable_basis: np.ndarray  # (42, r), orthonormal
    unidentifiable: list[Direction]  # the null directions, canonical and named
    weakest: list[Direction]  # the least-determined identifiable directions, named
    tolerance: float

    @property
    def rank(self) -> int:
        """The number of identifiable directions."""
        return self.identifiable_basis.shape[1]

    @property
    def unidentifiable_basis(self) -> np.ndarray:
        """An orthonormal basis (42, 42 - rank) of the unidentifiable directions."""
        if not self.unidentifiable:
            return np.zeros((PARAMETER_COUNT, 0))
        return scipy.linalg.orth(np.column_stack([d.vector for d in self.unidentifiable]))

    def parameter_identifiable(self) -> np.ndarray:
        """Which parameters (42,) lie in the identifiable subspace (their unit vector's part
        outside it below 1e-6)."""
        N = self.unidentifiable_basis
        return np.linalg.norm(N, axis=1) < 1e-6


def observability_index(singular_values: ArrayLike, poses: int) -> float:
    """Borm & Menq's O1 = (σ_1 ⋯ σ_L)^(1/L) / √m, m the number of poses (0 if any σ is)."""
    s = np.asarray(singular_values, float)
    if np.any(s <= 0):
        return 0.0
    return float(np.exp(np.mean(np.log(s))) / np.sqrt(poses))


def _mean_rotation(quaternions: ArrayLike) -> np.ndarray:
    """The rotation matrix of the quaternions' average (principal eigenvector of Σ q qᵀ)."""
    q = np.asarray(quaternions, float)
    _, vectors = np.linalg.eigh(q.T @ q)
    return rotation_matrix(vectors[:, -1])


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b of two 3-vectors, as ``np.cross`` forms it (ten times faster on one pair)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                     a[0] * b[1] - a[1] * b[0]])


def _leg_frames(u: np.ndarray, quaternions: ArrayLike) -> list[np.ndarray]:
    """Per leg, the 7 x 7 orthogonal map from (a_i, b_i, δ_i) to leg-aligned coordinates:
    base point along / across (horizontal) / across (vertical plane) the leg's mean direction
    (of the unit legs u (K, 6, 3)) in B, the same for the platform point in P (at the poses'
    mean orientation), the offset."""
    mean_rotation = _mean_rotation(quaternions)
    frames = []
    for i in range(6):
        along = u[:, i].mean(axis=0)
        along /= np.linalg.norm(along)
        horizontal = _cross(along, np.array([0.0, 0.0, 1.0]))
        if np.linalg.norm(horizontal) < 1e-6:
            horizontal = _cross(along, np.array([1.0, 0.0, 0.0]))
        horizontal /= np.linalg.norm(horizontal)
        E = np.array([along, horizontal, _cross(along, horizontal)])
        T = np.zeros((7, 7))
        T[:3, :3] = E
        T[3:6, 3:6] = E @ mean_rotation  # rows R̄ᵀ e: the same directions in P
        T[6, 6] = 1.0
        frames.append(T)
    return frames


_AXES = ("along leg {i}", "across leg {i} (horizontally)", "across leg {i} (in its vertical "
         "plane)")


def describe_direction(leg: int, aligned: ArrayLike) -> str:
    """Words for a direction of leg ``leg``'s parameters given in leg-aligned coordinates
    (7,): its large components (at least 20 % of the largest), the offset first, e.g. "leg 3
    offset and platform point 3 along leg 3", then the combination's coefficients."""
    c = np.asarray(aligned, float)
    c = c / np.max(np.abs(c))
    large = np.abs(c) >= 0.2
    parts = []
    if large[6]:
        parts.append(f"leg {leg} offset")
    for axis in range(3):
        points = [name for name, index in (("platform point", 3 + axis), ("base point", axis))
                  if large[index]]
        if len(points) == 2:
            ratio = c[3 + axis] / c[axis]
            how = " moved together" if abs(ratio - 1) < 0.1 else " moved oppositely" if \
                abs(ratio + 1) < 0.1 else ""
            parts.append(f"platform point {leg} and base point {leg}{how} "
                         f"{_AXES[axis].format(i=leg)}")
        elif points:
            parts.append(f"{points[0]} {leg} {_AXES[axis].format(i=leg)}")
    labels = ["a·along", "a·across_h", "a·across_v", "b·along", "b·across_h", "b·across_v", "δ"]
    combination = " ".join(f"{c[j]:+.2f} {labels[j]}" for j in (6, 3, 4, 5, 0, 1, 2)
                           if large[j])
    return f"{' and '.join(parts)} ({combination})"


def _canonical(M: np.ndarray) -> np.ndarray:
    """A basis of the column space of M (7, d) with d unit entries at pivot rows (pivoted QR):
    sparse, so each vector names few parameters."""
    _, _, pivots = scipy.linalg.qr(M.T, pivoting=True)
    basis = M @ np.linalg.inv(M[pivots[:M.shape[1]], :])
    return basis / np.linalg.norm(basis, axis=0)


def identifiability(theta: ArrayLike, positions: ArrayLike, quaternions: ArrayLike, *,
                    tolerance: float = RELATIVE_SINGULAR_TOLERANCE, weakest: int = 6
                    ) -> Identifiability:
    """The SVD of the identification Jacobian at θ over the poses: the identifiable subspace,
    the named unidentifiable directions (σ < ``tolerance`` σ_max) and the ``weakest``
    least-determined identifiable ones, the condition numbers and O1."""
    if not 0 < tolerance < 1:
        raise ValueError(f"tolerance must be in (0, 1), got {tolerance}")
    R, _, J = _leg_kinematics(theta, positions, quaternions)
    G = _jacobian_of(R, J)
    count = len(G)
    values, vectors, largest = _leg_svds(G)
    frames = _leg_frames(J[..., :3], quaternions)
    null, candidates = [], []
    for i in range(6):
        keep = values[i] >= tolerance * largest
        for j in np.flatnonzero(keep):
            candidates.append((values[i][j] / largest, i, vectors[i][:, j]))
        if (~keep).any():
            T = frames[i]
            aligned = _canonical(T @ vectors[i][:, ~keep])
            block = G[:, i, PARAMETERS_PER_LEG * i:PARAMETERS_PER_LEG * (i + 1)]
            for column in aligned.T:
                local = T.T @ column
                vector = np.zeros(PARAMETER_COUNT)
                vector[PARAMETERS_PER_LEG * i:PARAMETERS_PER_LEG * (i + 1)] = local
                relative = float(np.linalg.norm(block @ local)) / largest
                null.append(Direction(i + 1, vector, relative, describe_direction(i + 1,
                                                                                  column)))
    candidates.sort(key=lambda item: item[0])
    weak = []
    for relative, i, local in candidates[:weakest]:
        vector = np.zeros(PARAMETER_COUNT)
        vector[PARAMETERS_PER_LEG * i:PARAMETERS_PER_LEG * (i + 1)] = local
        weak.append(Direction(i + 1, vector, float(relative),
                              describe_direction(i + 1, frames[i] @ local)))
    s = np.sort(np.concatenate(values))[::-1]
    kept = s[s >= tolerance * largest]
    with np.errstate(divide="ignore"):
        condition = float(s[0] / s[-1]) if s[-1] > 0 else float("inf")
    return Identifiability(
        singular_values=s, condition_number=condition,
        identifiable_condition_number=float(kept[0] / kept[-1]),
        observability_index=observability_index(s, count),
        identifiable_basis=_identifiable_basis(values, vectors, largest, tolerance),
        unidentifiable=null, weakest=weak, tolerance=float(tolerance))


def _leg_svds(G: np.ndarray) -> tuple[list[np.ndarray], list[np.ndarray], float]:
    """Per leg, the singular values (7,) (zeros appended below 7 poses) and right singular
    vectors (7, 7) of its block of the identification Jacobian G (K, 6, 42), and the largest
    singular value of all."""
    blocks = np.stack([G[:, i, PARAMETERS_PER_LEG * i:PARAMETERS_PER_LEG * (i + 1)]
                       for i in range(6)])
    # One batched SVD (the same LAPACK call per block); U (K, K) is formed only when fewer
    # than 7 poses leave Vt short without it.
    _, s, Vt = np.linalg.svd(blocks, full_matrices=len(G) < PARAMETERS_PER_LEG)
    padding = np.zeros(PARAMETERS_PER_LEG - s.shape[1])
    values = [np.concatenate([s[i], padding]) for i in range(6)]
    vectors = [Vt[i].T for i in range(6)]
    return values, vectors, max(float(v.max()) for v in values)


def _identifiable_basis(values: list[np.ndarray], vectors: list[np.ndarray], largest: float,
                        tolerance: float) -> np.ndarray:
    """The orthonormal basis (42, r) of the directions whose singular value (``_leg_svds``) is
    at least ``tolerance`` times the largest."""
    basis = []
    for i in range(6):
        keep = values[i] >= tolerance * largest
        embedded = np.zeros((PARAMETER_COUNT, PARAMETERS_PER_LEG))
        embedded[PARAMETERS_PER_LEG * i:PARAMETERS_PER_LEG * (i + 1)] = vectors[i]
        basis.append(embedded[:, keep])
    return np.column_stack(basis)


def orientation_spread(quaternions: ArrayLike) -> float:
    """The largest rotation (rad) of any pose from the first one's orientation."""
    q = np.asarray(quaternions, float).reshape(-1, 4)
    return float(np.max(rotation_angle_between(q[:1], q)))


class IdentifiedGeometryError(ValueError):
    """The fit's platform fails GspGeometry's checks (data that no platform near the nominal
    explains): a result, not a refusal of the input's form."""


@dataclasses.dataclass
class Calibration:
    """A fit's result. ``theta`` (42,) the identified parameters (``nominal`` where the data
    cannot tell), ``covariance`` (42, 42) m² and ``standard_deviations`` (42,) m from the
    residuals (s² (JᵀΣ⁻¹J)⁺ on the identifiable subspace); residuals (K, 6) m before (nominal)
    and after; ``variance_factor`` s² (1 when the noise model is right; with no noise model
    the residuals' variance, m²)."""

    nominal: np.ndarray
    theta: np.ndarray
    geometry: GspGeometry
    covariance: np.ndarray
    standard_deviations: np.ndarray
    variance_factor: float
    degrees_of_freedom: int
    identifiability: Identifiability
    residuals_before: np.ndarray
    residuals_after: np.ndarray
    iterations: int
    converged: bool
    noise: NoiseModel | None

    @property
    def change(self) -> np.ndarray:
        """θ - θ_nominal (42,), m."""
        return self.theta - self.nominal


def _evaluate(theta: np.ndarray, measurements: Measurements, R: np.ndarray,
              W: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """Residuals (6K,) and identification Jacobian (6K, 42) at θ, whitened by W (K, 6, 6)
    if given: what ``residuals`` and ``identification_jacobian`` give, from one leg
    kinematics at the poses' rotation matrices R (K, 3, 3), formed once per fit."""
    lengths, J = _leg_kinematics_at(theta, measurements.positions, R)
    e = lengths - _unpack(theta)[2] - measurements.readings
    if W is None:
        return e.ravel(), _jacobian_of(R, J).reshape(-1, PARAMETER_COUNT)
    # W_k G_k, G_k block diagonal: column block i is W_k's column i times leg i's row (the
    # products einsum would form, without its sums of exact zeros).
    G = W[:, :, :, None] * _leg_rows_of(R, J)[:, None, :, :]
    return np.einsum("kij,kj->ki", W, e).ravel(), G.reshape(-1, PARAMETER_COUNT)


def _whitening_at(theta: np.ndarray, measurements: Measurements, R: np.ndarray,
                  noise: NoiseModel | None) -> np.ndarray | None:
    """``noise.whitening`` at θ (None without a noise model)."""
    if noise is None:
        return None
    return noise._whitening_of(_leg_kinematics_at(theta, measurements.positions, R)[1])


def _levenberg_marquardt(theta0: np.ndarray, start: np.ndarray, basis: np.ndarray,
                         measurements: Measurements, R: np.ndarray, W: np.ndarray | None,
                         max_iterations: int) -> tuple[np.ndarray, int, bool]:
    """Minimises the residuals whitened by W over θ = θ0 + basis z (Marquardt's scaled
    damping, Nielsen's update), from ``start`` projected on the subspace (R: the poses'
    rotation matrices). Returns (θ, iterations, converged)."""
    def evaluate(z: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        theta = theta0 + basis @ z
        e, G = _evaluate(theta, measurements, R, W)
        return theta, e, G @ basis

    z = basis.T @ (start - theta0)
    theta, r, J = evaluate(z)
    cost = float(r @ r)
    # Small: the residuals are nearly linear in mm-sized changes, and a large damping relative
    # to diag(JᵀJ) stalls the weak directions (eigenvalues ~1e-5 of the diagonal).
    damping, growth = 1e-9, 2.0
    for iteration in range(1, max_iterations + 1):
        A, g = J.T @ J, J.T @ r
        scale = np.maximum(np.diag(A), 1e-300)
        step = -np.linalg.solve(A + damping * np.diag(scale), g)
        move = basis @ step
        if np.max(np.abs(move)) <= STEP_TOLERANCE:
            return theta, iteration, True
        moved = J @ step
        # The reduction the step promises, without cost - |r + J step|²'s cancellation.
        promised = -float(2.0 * (r @ moved) + moved @ moved)
        if promised <= REDUCTION_TOLERANCE * cost:
            return theta, iteration, True
        new_theta, new_r, new_J = evaluate(z + step)
        new_cost = float(new_r @ new_r)
        predicted = cost - float(np.sum((r + moved) ** 2))
        if new_cost < cost and predicted > 0:
            ratio = (cost - new_cost) / predicted
            z, theta, r, J, cost = z + step, new_theta, new_r, new_J, new_cost
            damping *= max(1.0 / 3.0, 1.0 - (2.0 * ratio - 1.0) ** 3)
            growth = 2.0
        else:
            damping *= growth
            growth *= 2.0
            if damping > 1e12:  # no step lowers the cost: at round-off if Gauss-Newton's is tiny
                newton = basis @ np.linalg.lstsq(J, -r, rcond=None)[0]
                return theta, iteration, bool(np.max(np.abs(newton)) < 1e-10)
    return theta, max_iterations, False


def _basis_at(theta: np.ndarray, positions: np.ndarray, R: np.ndarray,
              tolerance: float) -> np.ndarray:
    """``identifiability(...).identifiable_basis`` without naming the directions (the fit's
    passes need the subspace only); R the poses' rotation matrices."""
    J = _leg_kinematics_at(theta, positions, R)[1]
    values, vectors, largest = _leg_svds(_jacobian_of(R, J))
    return _identifiable_basis(values, vectors, largest, tolerance)


_blas: Any = None  # threadpoolctl's controller, made on the first fit


def _one_blas_thread() -> contextlib.AbstractContextManager[Any]:
    """BLAS limited to one thread: the fit's products are small (6K x 42), and a threaded one
    waits for every thread, so on a busy host (a core taken by another process) a 50-pose fit
    took 48 ms instead of 4.5 (the results are the same: threads split the output, not the
    sums). threadpoolctl comes with scikit-learn."""
    global _blas
    if _blas is None:
        from threadpoolctl import ThreadpoolController  # type: ignore[import-untyped]

        _blas = ThreadpoolController()
    return _blas.limit(limits=1, user_api="blas")


def calibrate(nominal: GspGeometry, measurements: Measurements, *,
              noise: NoiseModel | None = None, tolerance: float = RELATIVE_SINGULAR_TOLERANCE,
              max_iterations: int = 100) -> Calibration:
    """Identifies the 42 parameters from the measurements, starting from ``nominal``:
    Levenberg-Marquardt on the (whitened) residuals in the identifiable subspace (found at
    the nominal, then again at the solution with the whitening there), the unidentifiable
    directions left at nominal. ``noise`` None weighs every residual alike."""
    with _one_blas_thread():
        return _calibrate(nominal, measurements, noise, tolerance, max_iterations)


def _calibrate(nominal: GspGeometry, measurements: Measurements, noise: NoiseModel | None,
               tolerance: float, max_iterations: int) -> Calibration:
    """``calibrate``'s work."""
    if len(measurements) < MIN_POSES:
        raise ValueError(f"{len(measurements)} poses cannot calibrate 7 parameters per leg "
                         f"with residuals to spare: at least {MIN_POSES} are needed")
    theta0 = parameters_of(nominal)
    P, Q = measurements.positions, measurements.quaternions
    R = rotation_matrix(Q)
    theta, total, converged = theta0, 0, False
    basis = _basis_at(theta, P, R, tolerance)
    for fit in range(4):
        # Pass 1 with the subspace and whitening at the nominal, pass 2 with those at its
        # solution (which move it by ~1e-6 of the change); more only if the rank changed.
        theta, iterations, converged = _levenberg_marquardt(
            theta0, theta, basis, measurements, R, _whitening_at(theta, measurements, R, noise),
            max_iterations)
        total += iterations
        fitted_rank = basis.shape[1]
        basis = _basis_at(theta, P, R, tolerance)
        if fit >= 1 and basis.shape[1] == fitted_rank:
            break
    found = identifiability(theta, P, Q, tolerance=tolerance)  # its basis is ``basis``
    r, J = _evaluate(theta, measurements, R, _whitening_at(theta, measurements, R, noise))
    V = found.identifiable_basis
    Jr = J @ V
    information_inverse = np.linalg.inv(Jr.T @ Jr)  # r x r, condition ~1e5 at the worst
    freedom = len(r) - found.rank
    variance = float(r @ r) / freedom
    covariance = variance * V @ information_inverse @ V.T
    standard = np.sqrt(np.maximum(np.diag(covariance), 0.0))
    for direction in found.weakest:
        direction.standard_deviation = float(np.sqrt(max(
            direction.vector @ covariance @ direction.vector, 0.0)))
    try:
        identified = geometry_with(nominal, theta)
    except ValueError as error:
        raise IdentifiedGeometryError(f"the identified platform is not a valid geometry: "
                                      f"{error}") from None
    return Calibration(
        nominal=theta0, theta=theta, geometry=identified,
        covariance=covariance, standard_deviations=standard, variance_factor=variance,
        degrees_of_freedom=freedom, identifiability=found,
        residuals_before=_evaluate(theta0, measurements, R, None)[0].reshape(-1, 6),
        residuals_after=_evaluate(theta, measurements, R, None)[0].reshape(-1, 6),
        iterations=total,
        converged=converged, noise=noise)


def fk_pose_errors(geometry: GspGeometry,
                   measurements: Measurements) -> tuple[np.ndarray, np.ndarray]:
    """Forward kinematics of the readings under ``geometry`` (offsets applied by FK) against
    the measured poses: (position errors (K,) m, orientation errors (K,) rad), NaN where FK
    found no pose. Each solve starts from the measured pose."""
    fk = ForwardKinematics(geometry, initializer="home")
    guess = dual_quaternion(measurements.positions, measurements.quaternions)
    result = fk.solve(measurements.readings, initial_guess=guess)
    position = np.linalg.norm(result.position - measurements.positions, axis=1)
    orientation = rotation_angle_between(result.quaternion, measurements.quaternions)
    return position, orientation


def predicted_pose_errors(calibration: Calibration, positions: ArrayLike, quaternions: ArrayLike
                          ) -> dict[str, np.ndarray]:
    """Over poses (N,): the predicted pose error's standard deviation after calibration
    (position m, orientation rad: √trace of the 3 x 3 blocks of J⁻¹ G Cov Gᵀ J⁻ᵀ, J the leg
    Jacobian and G the identification Jacobian there) and the error the nominal geometry makes
    there (|J⁻¹ G (θ - θ_nominal)|, first order): a dict of (N,) arrays."""
    theta = calibration.theta
    J = pose_jacobian(theta, positions, quaternions)
    G = identification_jacobian(theta, positions, quaternions)
    sensitivity = np.linalg.solve(J, G)  # pose change per parameter change, (N, 6, 42)
    cov = np.einsum("nap,pq,nbq->nab", sensitivity, calibration.covariance, sensitivity)
    before = sensitivity @ (theta - calibration.nominal)
    return {
        "position_std_after_m": np.sqrt(np.trace(cov[:, :3, :3], axis1=1, axis2=2)),
        "orientation_std_after_rad": np.sqrt(np.trace(cov[:, 3:, 3:], axis1=1, axis2=2)),
        "position_error_before_m": np.linalg.norm(before[:, :3], axis=1),
        "orientation_error_before_rad": np.linalg.norm(before[:, 3:], axis=1),
    }


def perturbed_geometry(nominal: GspGeometry, rng: np.random.Generator, *,
                       joint_error: float = 2e-3, offset_error: float = 1e-3) -> GspGeometry:
    """A 'built' platform: every joint centre coordinate moved by uniform ±``joint_error``
    and every leg-reading offset uniform ±``offset_error`` (m) from ``nominal``'s."""
    return dataclasses.replace(
        nominal,
        base_points=nominal.base_points + rng.uniform(-joint_error, joint_error, (6, 3)),
        platform_points=nominal.platform_points + rng.uniform(-joint_error, joint_error,
                                                              (6, 3)),
        leg_reading_offsets=nominal.leg_reading_offsets + rng.uniform(-offset_error,
                                                                      offset_error, 6))


def simulate_measurements(truth: GspGeometry, positions: ArrayLike, quaternions: ArrayLike, *,
                          noise: NoiseModel | None = None,
                          rng: np.random.Generator | None = None,
                          times: ArrayLike | None = None) -> Measurements:
    """What an instrument and the legs of the platform ``truth`` report at the poses: the
    readings true length - offset, then the noise model's errors on poses and readings.
    ValueError naming the pose and the leg if a pose is outside ``truth``'s stroke."""
    positions = np.asarray(positions, float).reshape(-1, 3)
    quaternions = np.asarray(quaternions, float).reshape(-1, 4)
    theta = parameters_of(truth)
    _, lengths, _ = _leg_kinematics(theta, positions, quaternions)
    low, high = truth.stroke_limits
    outside = np.argwhere((lengths < low) | (lengths > high))
    if len(outside):
        k, i = outside[0]
        raise ValueError(f"pose {k + 1} needs leg {i + 1} at {lengths[k, i]:.4f} m, outside "
                         f"the platform's stroke [{low:g}, {high:g}] m ({len(outside)} leg "
                         "positions outside in all)")
    readings = lengths - truth.leg_reading_offsets
    if noise is not None:
        if rng is None:
            raise ValueError("simulating a noisy measurement needs an rng")
        positions, quaternions, readings = noise.perturb(positions, quaternions, readings,
                                                         rng)
    return Measurements(positions, quaternions, readings, times)


