"""The platform's geometry and inertial parameters: the one description every other part
(the SDF model, the kinematics, the trained initializers) is derived from."""

import dataclasses
import hashlib
from pathlib import Path

import numpy as np
import yaml
from pydrake.common.yaml import yaml_load_typed

from gsp_drake.errors import one_line
from gsp_drake.resources import model_file

TABLE1_YAML = "gsp_table1.yaml"

_ARRAY_SHAPES = {
    "base_points": (6, 3),
    "platform_points": (6, 3),
    "home_position": (3,),
    "platform_inertia": (3,),
    "leg_section_inertia": (3,),
    "stroke_limits": (2,),
}
_SCALARS = (
    "platform_mass",
    "leg_section_mass",
    "leg_section_com_offset",
    "leg_section_length",
    "max_leg_force",
)
# Design limits the workspace analysis respects; None (the Table 1 default): no limit.
_OPTIONAL_LIMITS = (
    "max_universal_angle_deg",  # the leg's deflection from its home direction at the base
    "max_ball_angle_deg",  # the same at the platform, in the platform's frame
    "min_leg_distance",  # m, between any two legs' axes (A_i to B_i)
)


def _geometry_file_schema():
    """The YAML schema of a geometry file: GspGeometry's fields, each optional (None: the
    Table 1 value)."""
    return dataclasses.make_dataclass("GeometryFile", [
        (f.name, (np.ndarray if f.name in _ARRAY_SHAPES else float) | None, None)
        for f in dataclasses.fields(GspGeometry)])


def _read_geometry_file(path):
    path = Path(path)
    try:
        loaded = yaml_load_typed(schema=_geometry_file_schema(), filename=str(path))
    except (RuntimeError, OSError, TypeError, ValueError, yaml.YAMLError) as error:
        raise ValueError(f"cannot read the geometry file {path}: {one_line(error)}") from None
    return {k: v for k, v in dataclasses.asdict(loaded).items() if v is not None}


_TABLE1_CACHE = {}


def _table1():
    if not _TABLE1_CACHE:
        _TABLE1_CACHE.update(_read_geometry_file(model_file(TABLE1_YAML)))
    return _TABLE1_CACHE


def _table1_field(name):
    """A field whose default is the Table 1 value (models/gsp_table1.yaml)."""
    return dataclasses.field(default_factory=lambda: _table1()[name])


@dataclasses.dataclass(frozen=True, eq=False)
class GspGeometry:
    """A 6-6 Gough-Stewart platform.

    ``base_points[i]`` is p_BoAi_B, the centre of universal joint i in the base frame B (which is
    welded to the world), ``platform_points[i]`` is p_PoBi_P, the centre of ball joint i in the
    platform frame P, and ``home_position`` is p_BoPo_B at the home pose (level platform). Every
    field left out takes its value from the paper's Table 1 (models/gsp_table1.yaml). Arrays are
    stored read-only, in metres, kilograms and newtons.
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

    def __post_init__(self):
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

    def _check_limits(self):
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

    def _validate(self):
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
        # The leg Jacobian at home (rows [u_i, b_i x u_i]; the kinematics layer has the general
        # one): a platform that cannot resist some motion there is no platform to control.
        home_legs = self.home_position + self.platform_points - self.base_points
        u = home_legs / np.linalg.norm(home_legs, axis=1, keepdims=True)
        sigma = np.linalg.svd(np.hstack([u, np.cross(self.platform_points, u)]),
                              compute_uv=False)
        if not sigma[-1] > 1e-9 * sigma[0]:
            raise ValueError(f"the home pose is singular (leg Jacobian condition number "
                             f"{sigma[0] / max(sigma[-1], 1e-300):.3g}): some platform motion "
                             "changes no leg length there; move home_position or the joints")
        legs = self.home_leg_lengths
        if np.any(legs < low) or np.any(legs > high):
            raise ValueError(
                f"the home leg lengths {np.round(legs, 4)} m lie outside stroke_limits "
                f"{self.stroke_limits} m: set stroke_limits or home_position"
            )

    @classmethod
    def default(cls):
        """The platform of the paper's Table 1, with our home pose and stroke."""
        return cls()

    @classmethod
    def from_yaml(cls, path):
        """Loads a geometry file; fields it leaves out take the Table 1 values."""
        return cls(**_read_geometry_file(path))

    def with_mass_scale(self, scale):
        """The same platform with every mass and rotational inertia (platform and leg
        sections) times ``scale``: the simulated plant of a mass-mismatch scenario. Each body
        keeps its unit inertia I · (1/m), computed as Drake's parser does, so the plant equals
        the nominal one with its masses scaled in a Context to the last bit."""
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
    def home_quaternion(self):
        return np.array([1.0, 0.0, 0.0, 0.0])

    @property
    def home_leg_lengths(self):
        return np.linalg.norm(self.home_position + self.platform_points - self.base_points, axis=1)

    def to_dict(self):
        """Plain-list form of every field (for YAML/JSON and for storing beside a model)."""
        out = {}
        for field in dataclasses.fields(self):
            value = getattr(self, field.name)
            out[field.name] = value.tolist() if isinstance(value, np.ndarray) else value
        return out

    def arrays(self):
        """Every field as a flat float array, in field order (for storing with a model)."""
        return np.concatenate(
            [np.ravel(np.nan if getattr(self, field.name) is None else getattr(self, field.name))
             for field in dataclasses.fields(self)]
        )

    def fingerprint(self):
        """A short hash that changes whenever any field changes."""
        return hashlib.sha256(np.round(self.arrays(), 12).tobytes()).hexdigest()[:16]

    def __eq__(self, other):
        if not isinstance(other, GspGeometry):
            return NotImplemented
        return np.array_equal(self.arrays(), other.arrays(), equal_nan=True)

    def __hash__(self):
        return hash(self.fingerprint())
