import numpy as np
import pytest

from gsp_drake import GspGeometry
from gsp_drake.resources import model_file


def test_default_is_table1(geometry):
    assert geometry.base_points.shape == (6, 3)
    np.testing.assert_allclose(geometry.base_points[0], [0.7818, 0.6235, 0.0])
    np.testing.assert_allclose(geometry.platform_points[3], [-0.3830, -0.3214, 0.0])
    np.testing.assert_allclose(np.linalg.norm(geometry.base_points[:, :2], axis=1), 1.0,
                               atol=1e-3)
    np.testing.assert_allclose(np.linalg.norm(geometry.platform_points[:, :2], axis=1), 0.5,
                               atol=1e-3)
    assert geometry.platform_mass == 1.5
    np.testing.assert_allclose(geometry.platform_inertia, [0.08] * 3)
    assert geometry.leg_section_mass == 0.1
    assert GspGeometry.from_yaml(model_file("gsp_table1.yaml")) == geometry


def test_arrays_are_read_only(geometry):
    with pytest.raises(ValueError):
        geometry.base_points[0, 0] = 1.0


def test_custom_geometry_keeps_table1_for_the_rest(other_geometry, geometry):
    assert other_geometry.platform_mass == 3.0
    assert other_geometry.leg_section_mass == geometry.leg_section_mass
    assert other_geometry != geometry
    assert other_geometry.fingerprint() != geometry.fingerprint()


@pytest.mark.parametrize("kwargs, message", [
    (dict(base_points=np.zeros((5, 3))), "base_points must have shape"),
    (dict(home_position=[0, 0, np.nan]), "finite"),
    (dict(platform_mass=-1.0), "platform_mass must be positive"),
    (dict(stroke_limits=[1.4, 1.1]), "stroke_limits"),
    (dict(home_position=[0, 0, 3.0]), "outside stroke_limits"),
    (dict(platform_points=np.tile([0.1, 0.0, 0.0], (6, 1))), "collinear"),
])
def test_bad_geometry_is_refused(kwargs, message):
    with pytest.raises(ValueError, match=message):
        GspGeometry(**kwargs)


def test_malformed_geometry_file(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("base_points: [[1, 2, 3]]\nunknown_field: 3\n")
    with pytest.raises(ValueError, match="cannot read the geometry file"):
        GspGeometry.from_yaml(path)
    path.write_text("base_points: [[1, 2, 3]]\n")
    with pytest.raises(ValueError, match="base_points must have shape"):
        GspGeometry.from_yaml(path)
