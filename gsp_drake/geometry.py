"""The platform's geometry and inertial parameters: the one description every other part
(the SDF model, the kinematics, the trained initializers) is derived from."""

import dataclasses
import hashlib
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from numpy.typing import ArrayLike, NDArray
from pydrake.common.yaml import yaml_load_typed

from gsp_drake import files
from gsp_drake.errors import one_line
from gsp_drake.jacobian import leg_jacobians
from gsp_drake.resources import model_file

TABLE1_YAML = "gsp_table1.yaml"

_ARRAY_SHAPES = {
    "base_points": (6, 3),
    "platform_points": (6, 3),
    "home_position": (3,),
    "platform_inertia": (3,),
    "leg_section_inertia": (3,),
    "stroke_limits": (2,),
    "leg_reading_offsets": (6,),
}
_SCALARS = (
    "platform_mass",
    "leg_section_mass",
    "leg_section_com_offset",
    "leg_section_length",
    "max_leg_force",
)
# The largest 2-norm condition number κ of the leg Jacobian J (rows [u_i, b_i x u_i]) a home
# pose may have. Beyond it the platform is singular for every practical purpose: in its weakest
# direction the platform stiffness Jᵀ k J is below 1e-8 of its strongest (1/κ²), the leg forces
# that hold a wrench and the pose error a leg-length error makes grow as κ, and the FK
# estimator flags its solves there as ill-conditioned (its ``condition_limit``, 1e4). Sound
# designs are far below: Table 1 3.2, the tests' other platforms 2 to 7; platform joints on a
# 1 µm circle give 2.1e6 (and a workspace report of round-off figures).
HOME_CONDITION_LIMIT = 1e4

# Design limits the workspace analysis respects; None (the Table 1 default): no limit.
_OPTIONAL_LIMITS = (
    "max_universal_angle_deg",  # the leg's deflection from its home direction at the base
    "max_ball_angle_deg",  # the same at the platform, in the platform's frame
    "min_leg_distance",  # m, between any two legs' axes (A_i to B_i)
)


def _geometry_file_schema() -> type:
    """The YAML schema of a geometry file: GspGeometry's fields, each optional (None: the
    Table 1 value)."""
    return dataclasses.make_dataclass("GeometryFile", [
        (f.name, (np.ndarray if f.name in _ARRAY_SHAPES else float) | None, None)
        for f in dataclasses.fields(GspGeometry)])


def _read_geometry_file(path: str | Path) -> dict[str, Any]:
    path = Path(path)
    _, text = files.read_yaml(path, "geometry file")  # aliases refused before drake's loader
    try:
        loaded = yaml_load_typed(schema=_geometry_file_schema(), data=text)
    except (RuntimeError, OSError, TypeError, ValueError, yaml.YAMLError) as error:
        raise ValueError(f"cannot read the geometry file {path}: {one_line(error)}") from None
    return {k: v for k, v in dataclasses.asdict(loaded).items() if v is not None}


def min_leg_distances(base_points: ArrayLike, platform_joints: ArrayLike) -> NDArray[np.float64]:
    """The smallest distance between any two legs' axes (segments A_i B_i), (N,): base joints
    A (6, 3) and platform joints B (N, 6, 3), both in the base frame."""
    b = np.asarray(platform_joints, float).reshape(-1, 6, 3)
    a = np.broadcast_to(np.asarray(base_points, float), b.shape)
    best = np.full(len(a), np.inf)
    for i in range(6):
        for j in range(i + 1, 6):
            best = np.minimum(best, _segment_pair_distances(a[:, i], b[:, i], a[:, j], b[:, j]))
    return best


def _segment_pair_distances(p1: NDArray[np.float64], q1: NDArray[np.float64],
                            p2: NDArray[np.float64], q2: NDArray[np.float64]
                            ) -> NDArray[np.float64]:
    """Distance between segments p1q1 and p2q2, batched (clamped closest points)."""
    d1, d2, r = q1 - p1, q2 - p2, p1 - p2
    a, e = np.einsum("ni,ni->n", d1, d1), np.einsum("ni,ni->n", d2, d2)
    f, c = np.einsum("ni,ni->n", d2, r), np.einsum("ni,ni->n", d1, r)
    b = np.einsum("ni,ni->n", d1, d2)
    denominator = a * e - b * b
    s = np.where(denominator > 1e-12, np.clip((b * f - c * e) / np.where(
        denominator > 1e-12, denominator, 1.0), 0, 1), 0.0)
    t = np.clip((b * s + f) / e, 0, 1)
    s = np.clip((b * t - c) / a, 0, 1)
    gap = (p1 + d1 * s[:, None]) - (p2 + d2 * t[:, None])
    return np.linalg.norm(gap, axis=1)


_TABLE1_CACHE: dict[str, Any] = {}


def _table1() -> dict[str, Any]:
    if not _TABLE1_CACHE:
        _TABLE1_CACHE.update(_read_geometry_file(model_file(TABLE1_YAML)))
    return _TABLE1_CACHE


def _table1_field(name: str) -> Any:
    """A field whose default is the Table 1 value (models/gsp_table1.yaml)."""
    return dataclasses.field(default_factory=lambda: _table1()[name])


@dataclasses.dataclass(frozen=True, eq=False)
class GspGeometry:
    """A 6-6 Gough-Stewart platform.

    ``base_points[i]`` is p_BoAi_B, the centre of universal joint i in the base frame B (which is
    welded to the world), ``platform_points[i]`` is p_PoBi_P, the centre of ball joint i in the
    platform frame P, and ``home_position`` is p_BoPo_B at the home pose (level platform).
    ``leg_reading_offsets`` (m) map leg sensor readings to true lengths: true = reading + offset
    (what kinematic calibration identifies; zero by default). Every field left out takes its
    value from the paper's Table 1 (models/gsp_table1.yaml). Arrays are stored read-only, in
    metres, kilograms and newtons.

    Attributes:
        base_points: (6, 3) the universal joints' centres p_BoAi_B (m).
        platform_points: (6, 3) the ball joints' centres p_PoBi_P (m).
        home_position: (3,) the platform origin at home, p_BoPo_B (m); the platform is level.
        platform_mass: the platform's mass (kg).
        platform_inertia: (3,) its principal moments of inertia (kg m²).
        leg_section_mass: each leg section's mass (kg).
        leg_section_com_offset: a section's centre of mass from its outer joint (m).
        leg_section_inertia: (3,) a section's moments of inertia (kg m²).
        leg_section_length: a section's length (m; visual only).
        stroke_limits: (2,) the shortest and longest leg length (m).
        max_leg_force: the legs' effort limit (N).
        max_universal_angle_deg: the largest universal-joint deflection (None: no limit).
        max_ball_angle_deg: the largest ball-joint deflection (None: no limit).
        min_leg_distance: the smallest distance between two legs' axes (m; None: no limit).
        leg_reading_offsets: (6,) true length = reading + offset (m).

    Raises:
        ValueError: naming the field: a wrong shape, NaN, a non-positive mass, collinear
            joints, a home pose outside the stroke or with a leg Jacobian condition number
            above ``HOME_CONDITION_LIMIT``.
    """

    base_points: np.ndarray = _table1_field("base_points")
    platform_points: np.ndarray = _table1_field("platform_points")
    home_position: np.ndarray = _table1_field("home_position")
    platform_mass: float = _table1_field("platform_mass")
    platform_inertia: np.ndarray = _table1_field("platform_inertia")
    leg_section_mass: float = _table1_field("leg_section_mass")
    leg_section_com_offset: float = _table1_field("leg_section_com_offset")
    leg_section_inertia: np.ndarray = _table1_field("leg_section_inertia")
    leg_section_length: float = _table1_field("leg_section_length")
    stroke_limits: np.ndarray = _table1_field("stroke_limits")
    max_leg_force: float = _table1_field("max_leg_force")
    max_universal_angle_deg: float | None = None
    max_ball_angle_deg: float | None = None
    min_leg_distance: float | None = None
    # m, per leg: true length = reading + offset (the encoder zero; kinematic calibration
    # identifies it). Applied by FK to the readings it is given; zero by default.
    leg_reading_offsets: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(6))

    def __post_init__(self) -> None:
        for name, shape in _ARRAY_SHAPES.items():
            value = getattr(self, name)
            try:
                array = np.array(value, dtype=float)
            except (TypeError, ValueError):
                raise ValueError(f"GspGeometry.{name} must be numeric, got {value!r}") from None
            if array.shape != shape:
                raise ValueError(f"GspGeometry.{name} must have shape {shape}, got {array.shape}")
            if not np.all(np.isfinite(array)):
                raise ValueError(f"GspGeometry.{name} must be finite, got {array}")
            array.setflags(write=False)
            object.__setattr__(self, name, array)
        for name in _SCALARS:
            value = getattr(self, name)
            try:
                value = float(value)
            except (TypeError, ValueError):
                raise ValueError(f"GspGeometry.{name} must be a number, got {value!r}") from None
            if not np.isfinite(value) or value <= 0:
                raise ValueError(f"GspGeometry.{name} must be positive and finite, got {value}")
            object.__setattr__(self, name, value)
        self._validate()

    def _check_limits(self) -> None:
        for name in _OPTIONAL_LIMITS:
            value = getattr(self, name)
            if value is None:
                continue
            try:
                value = float(value)
            except (TypeError, ValueError):
                raise ValueError(f"GspGeometry.{name} must be a number or None, got "
                                 f"{value!r}") from None
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"GspGeometry.{name} must be positive and finite, got {value}")
            object.__setattr__(self, name, value)

    def _validate(self) -> None:
        self._check_limits()
        if np.any(self.platform_inertia <= 0):
            raise ValueError(f"platform_inertia must be positive, got {self.platform_inertia}")
        if np.any(self.leg_section_inertia < 0):
            raise ValueError(
                f"leg_section_inertia must be non-negative, got {self.leg_section_inertia}"
            )
        low, high = self.stroke_limits
        if not 0 < low < high:
            raise ValueError(f"stroke_limits must satisfy 0 < min < max, got {self.stroke_limits}")
        for points, name in ((self.base_points, "base_points"),
                             (self.platform_points, "platform_points")):
            if np.linalg.matrix_rank(points - points.mean(axis=0), tol=1e-6) < 2:
                raise ValueError(f"{name} are collinear: the platform would be singular")
        legs = self.home_leg_lengths
        if np.any(legs < low) or np.any(legs > high):
            raise ValueError(
                f"the home leg lengths {np.round(legs, 4)} m lie outside stroke_limits "
                f"{self.stroke_limits} m: set stroke_limits or home_position"
            )
        condition = self.home_condition_number
        if not condition <= HOME_CONDITION_LIMIT:
            raise ValueError(
                f"the home pose is singular or nearly so: its leg Jacobian condition number "
                f"{condition:.4g} exceeds the limit {HOME_CONDITION_LIMIT:.0e} (some platform "
                "motion barely changes any leg length there); move home_position or the joints")
        if self.min_leg_distance is not None:
            # The workspace analysis counts only poses that keep it: home must be one of them.
            home = float(min_leg_distances(self.base_points,
                                           self.home_position + self.platform_points)[0])
            if home < self.min_leg_distance:
                raise ValueError(f"GspGeometry.min_leg_distance = {self.min_leg_distance:g} m: "
                                 f"two legs' axes come within {home:.4g} m of each other at "
                                 "the home pose")

    @classmethod
    def default(cls) -> "GspGeometry":
        """The platform of the paper's Table 1, with our home pose and stroke.

        Returns:
            The Table 1 geometry (models/gsp_table1.yaml).
        """
        return cls()

    @classmethod
    def from_yaml(cls, path: str | Path) -> "GspGeometry":
        """Loads a geometry file; fields it leaves out take the Table 1 values.

        Args:
            path: a YAML file with the keys of models/gsp_table1.yaml (aliases refused).

        Returns:
            The geometry.

        Raises:
            ValueError: naming the file and the field, for a file or a platform that cannot
                be used.
        """
        fields = _read_geometry_file(path)
        try:
            return cls(**fields)
        except ValueError as error:
            raise ValueError(f"geometry file {path}: {error}") from None

    def with_mass_scale(self, scale: float) -> "GspGeometry":
        """The same platform with every mass and rotational inertia times ``scale``.

        The simulated plant of a mass-mismatch scenario (platform and leg sections). Each
        body keeps its unit inertia I · (1/m), computed as Drake's parser does, so the plant
        equals the nominal one with its masses scaled in a Context to the last bit.

        Args:
            scale: the factor, positive and finite.

        Returns:
            A new geometry.

        Raises:
            ValueError: ``scale`` is not positive and finite.
        """
        if not (np.isfinite(scale) and scale > 0):
            raise ValueError(f"mass scale must be positive and finite, got {scale}")
        platform_mass = scale * self.platform_mass
        leg_section_mass = scale * self.leg_section_mass
        return dataclasses.replace(
            self, platform_mass=platform_mass,
            platform_inertia=self.platform_inertia * (1.0 / self.platform_mass) * platform_mass,
            leg_section_mass=leg_section_mass,
            leg_section_inertia=self.leg_section_inertia * (1.0 / self.leg_section_mass)
            * leg_section_mass)

    @property
    def home_quaternion(self) -> np.ndarray:
        """The home orientation (1, 0, 0, 0): level (w, x, y, z)."""
        return np.array([1.0, 0.0, 0.0, 0.0])

    @property
    def home_condition_number(self) -> float:
        """The 2-norm condition number of the leg Jacobian (``gsp_drake.jacobian``) at the
        home pose (inf if singular): there R = I, so the arms are the platform points. What
        ``gsp-drake workspace`` reports as home_condition_number."""
        J, _ = leg_jacobians(self.home_position, self.platform_points, self.base_points)
        sigma = np.linalg.svd(J, compute_uv=False)
        return float(sigma[0] / sigma[-1]) if sigma[-1] > 0 else np.inf

    @property
    def home_leg_lengths(self) -> np.ndarray:
        """The six leg lengths at the home pose (m)."""
        return np.linalg.norm(self.home_position + self.platform_points - self.base_points, axis=1)

    def to_dict(self) -> dict[str, Any]:
        """Every field in plain form, for YAML/JSON and for storing beside a model.

        Returns:
            Field name -> value (arrays as nested lists).
        """
        out: dict[str, Any] = {}
        for field in dataclasses.fields(self):
            value = getattr(self, field.name)
            out[field.name] = value.tolist() if isinstance(value, np.ndarray) else value
        return out

    def arrays(self) -> np.ndarray:
        """Every field as one flat float array, for storing with a model.

        Returns:
            The fields' values in field order (None as NaN).
        """
        return np.concatenate(
            [np.ravel(np.nan if getattr(self, field.name) is None else getattr(self, field.name))
             for field in dataclasses.fields(self)]
        )

    def fingerprint(self) -> str:
        """A short hash that changes whenever any field changes.

        Returns:
            16 hex digits of the SHA-256 of ``arrays`` (rounded to 1e-12).
        """
        return hashlib.sha256(np.round(self.arrays(), 12).tobytes()).hexdigest()[:16]

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, GspGeometry):
            return NotImplemented
        return np.array_equal(self.arrays(), other.arrays(), equal_nan=True)

    def __hash__(self) -> int:
        return hash(self.fingerprint())
