import os

os.environ.setdefault("MPLBACKEND", "Agg")

import importlib.util  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from gsp_drake.geometry import GspGeometry  # noqa: E402
from gsp_drake.kinematics import Workspace, sample_poses  # noqa: E402

SCRIPTS = Path(__file__).resolve().parent.parent / "scripts"


def load_script(name):
    """A module of scripts/ (e.g. the model checks the README's figures come from)."""
    spec = importlib.util.spec_from_file_location(f"gsp_scripts_{name}", SCRIPTS / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="session")
def geometry():
    return GspGeometry.default()


@pytest.fixture(scope="session")
def poses(geometry):
    """200 admissible workspace poses (position, quaternion)."""
    return sample_poses(geometry, Workspace(), 200, np.random.default_rng(42))


@pytest.fixture(scope="session")
def other_geometry():
    """A different 6-6 platform: a 3-3-like layout with radii 0.8 / 0.35 m, other masses."""
    angles_a = np.deg2rad([-15, 15, 105, 135, 225, 255])
    angles_b = np.deg2rad([-45, 45, 75, 165, 195, 285])
    a = np.column_stack([0.8 * np.cos(angles_a), 0.8 * np.sin(angles_a), np.zeros(6)])
    b = np.column_stack([0.35 * np.cos(angles_b), 0.35 * np.sin(angles_b), np.zeros(6)])
    return GspGeometry(base_points=a, platform_points=b, home_position=[0, 0, 0.9],
                       platform_mass=3.0, stroke_limits=[0.8, 1.3])
