"""Pose planning for a calibration: reachable poses that maximise Borm & Menq's observability
index O1 = (σ_1 ⋯ σ_42)^(1/42) / √N (a D-optimal design: for fixed N, O1 grows with
det(JᵀJ)), by a greedy start and Fedorov exchanges over candidates drawn from the workspace
(``gsp_drake.calibration.model`` has the identification Jacobian)."""

import dataclasses

import numpy as np
from numpy.typing import ArrayLike

from gsp_drake.calibration.model import (
    MIN_POSES,
    PARAMETERS_PER_LEG,
    identifiability,
    identification_jacobian,
    parameters_of,
)
from gsp_drake.geometry import GspGeometry
from gsp_drake.kinematics import design
from gsp_drake.kinematics.poses import rpy_quaternion
from gsp_drake.kinematics.workspace import Workspace, is_admissible

# The planning and measurement defaults: candidates drawn within this box about home (which
# the stroke, joint limits, stroke margin and condition limit then cut down).
PLAN_TRANSLATION = 0.25  # m, on each axis
PLAN_ROTATION_DEG = 25.0  # roll, pitch and yaw each
PLAN_STROKE_MARGIN = 0.01  # m: the built platform differs by millimetres from the drawing
PLAN_MAX_CONDITION = 50.0
PLAN_CANDIDATES = 3000
@dataclasses.dataclass
class PosePlan:
    """Planned calibration poses and the nominal platform's O1 and condition number there."""

    positions: np.ndarray  # (N, 3)
    quaternions: np.ndarray  # (N, 4)
    observability_index: float
    condition_number: float
    candidates: int  # how many reachable candidates the poses were chosen from


def candidate_poses(geometry: GspGeometry, count: int, rng: np.random.Generator, *,
                    translation: float = PLAN_TRANSLATION,
                    rotation_deg: float = PLAN_ROTATION_DEG,
                    stroke_margin: float = PLAN_STROKE_MARGIN,
                    max_condition: float = PLAN_MAX_CONDITION) -> tuple[np.ndarray, np.ndarray]:
    """``count`` reachable poses drawn uniformly in the box ±``translation`` m about home,
    roll/pitch/yaw ±``rotation_deg`` (as ``workspace.sample_poses`` draws): within the stroke
    less ``stroke_margin``, with a leg Jacobian condition number up to ``max_condition``
    (``workspace.is_admissible``) and within the geometry's joint-deflection and leg-distance
    limits (``design.reachable``). ValueError if, after 20 000 draws, fewer than 1 in 200 is
    reachable."""
    workspace = Workspace(translation_xy=translation, translation_z=translation,
                          rotation_deg=rotation_deg, stroke_margin=stroke_margin,
                          max_condition=max_condition)
    limits = np.full(3, translation)
    angle = np.deg2rad(rotation_deg)
    positions: list[np.ndarray] = []
    quaternions: list[np.ndarray] = []
    have, drawn = 0, 0
    while have < count:
        if drawn >= 20_000 and have < drawn / 200:
            raise ValueError(f"only {have} of {drawn} poses drawn within ±{translation:g} m "
                             f"and ±{rotation_deg:g}° of home are reachable (stroke less "
                             f"{stroke_margin:g} m, condition number <= {max_condition:g}, "
                             "joint limits): too few admissible poses to plan from")
        n = max(2 * (count - have), 1000)
        p = geometry.home_position + rng.uniform(-1, 1, size=(n, 3)) * limits
        rpy = rng.uniform(-1, 1, size=(n, 3)) * angle
        q = rpy_quaternion(rpy[:, 0], rpy[:, 1], rpy[:, 2])
        keep = is_admissible(geometry, workspace, p, q) & design.reachable(geometry, p, q)
        positions.append(p[keep])
        quaternions.append(q[keep])
        have += int(keep.sum())
        drawn += n
    return np.concatenate(positions)[:count], np.concatenate(quaternions)[:count]


def _leg_rows(theta: ArrayLike, positions: ArrayLike, quaternions: ArrayLike) -> np.ndarray:
    """Per pose and leg, the 7 Jacobian entries of that leg's row (N, 6, 7)."""
    G = identification_jacobian(theta, positions, quaternions)
    return np.stack([G[:, i, PARAMETERS_PER_LEG * i:PARAMETERS_PER_LEG * (i + 1)]
                     for i in range(6)], axis=1)


def plan_poses(geometry: GspGeometry, count: int, rng: np.random.Generator, *,
               candidates: int = PLAN_CANDIDATES, translation: float = PLAN_TRANSLATION,
               rotation_deg: float = PLAN_ROTATION_DEG) -> PosePlan:
    """``count`` distinct reachable poses, of ``candidates`` drawn by ``candidate_poses``,
    maximising the nominal platform's observability index (``choose_poses``)."""
    if candidates < count:
        raise ValueError(f"candidates ({candidates}) must be at least the poses ({count})")
    P, Q = candidate_poses(geometry, candidates, rng, translation=translation,
                           rotation_deg=rotation_deg)
    return choose_poses(geometry, count, P, Q)


def choose_poses(geometry: GspGeometry, count: int, positions: ArrayLike, quaternions: ArrayLike, *,
                 sweeps: int = 20) -> PosePlan:
    """The ``count`` distinct poses of the candidates (positions (C, 3), quaternions (C, 4))
    that maximise the observability index O1 of the nominal platform: greedy (each pose the
    one that raises log det(JᵀJ) most), then Fedorov exchanges (swap a chosen pose for a
    candidate while that raises it) until no swap helps. Per leg the information is a 7 x 7
    matrix (the Jacobian is block diagonal), so a pose's gain is Σ_i log(1 + g_iᵀ M_i⁻¹ g_i)."""
    if count < MIN_POSES:
        raise ValueError(f"count must be at least {MIN_POSES} (7 parameters per leg and "
                         f"residuals to spare), got {count}")
    P, Q = np.asarray(positions, float), np.asarray(quaternions, float)
    if len(P) < count:
        raise ValueError(f"{len(P)} candidates cannot give {count} distinct poses")
    theta = parameters_of(geometry)
    rows = _leg_rows(theta, P, Q)  # (C, 6, 7)
    outer = np.einsum("cia,cib->ciab", rows, rows)
    ridge = 1e-9 * np.eye(PARAMETERS_PER_LEG)

    def gains(information: np.ndarray, available: np.ndarray) -> np.ndarray:
        inverse = np.linalg.inv(information)  # (6, 7, 7)
        quadratic = np.einsum("cia,iab,cib->ci", rows, inverse, rows)
        gain = np.log1p(quadratic).sum(axis=1)
        gain[~available] = -np.inf
        return gain

    chosen = []
    available = np.ones(len(P), bool)
    information = np.broadcast_to(ridge, (6, 7, 7)).copy()
    for _ in range(count):
        best = int(np.argmax(gains(information, available)))
        chosen.append(best)
        available[best] = False
        information += outer[best]
    for _ in range(sweeps):
        swapped = False
        for slot in range(count):
            old = chosen[slot]
            without = information - outer[old]
            gain = gains(without, available)
            best = int(np.argmax(gain))
            own = float(np.log1p(np.einsum("ia,iab,ib->i", rows[old], np.linalg.inv(without),
                                           rows[old])).sum())
            if gain[best] > own + 1e-9:
                chosen[slot] = best
                available[old], available[best] = True, False
                information = without + outer[best]
                swapped = True
        if not swapped:
            break
    found = identifiability(theta, P[chosen], Q[chosen])
    return PosePlan(P[chosen], Q[chosen], found.observability_index, found.condition_number,
                    len(P))


