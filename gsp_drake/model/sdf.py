"""The SDFormat text of a platform's closed-chain model, generated from its ``GspGeometry``
(the one source of the geometry: edit the geometry YAML, never the SDF).

Mechanism (per leg i): ``lower_i`` hangs on the base by the universal joint ``universal_i`` at
A_i; ``upper_i`` slides on it along the leg axis through the actuated prismatic joint
``prismatic_i``; ``upper_i``'s origin, the ball centre B_i, is held on the platform by a
``drake:ball_constraint``. Each leg frame L_i has +z along the leg from A_i to B_i; at the home
pose the universal angles and prismatic positions are all zero, so the leg length is
r_i = r_home_i + q_prismatic_i.
"""

from collections.abc import Sequence
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike
from pydrake.math import RollPitchYaw, RotationMatrix

from gsp_drake import files
from gsp_drake.geometry import GspGeometry
from gsp_drake.resources import model_file

MODEL_NAME = "gough_stewart"
DEFAULT_SDF = "gough_stewart.sdf"


def default_sdf_path() -> Path:
    """The shipped SDF of the Table 1 platform.

    Returns:
        The installed models/gough_stewart.sdf.
    """
    return model_file(DEFAULT_SDF)


def leg_frame_rotations(geometry: GspGeometry) -> np.ndarray:
    """R_BL_i (6, 3, 3): z along the home leg direction, x horizontal where possible."""
    legs = geometry.home_position + geometry.platform_points - geometry.base_points
    rotations = []
    for leg in legs:
        z = leg / np.linalg.norm(leg)
        helper = np.array([0.0, 0.0, 1.0]) if abs(z[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
        x = np.cross(helper, z)
        x /= np.linalg.norm(x)
        rotations.append(np.column_stack([x, np.cross(z, x), z]))
    return np.array(rotations)


def _num(x: float) -> str:
    return repr(float(x))


def _fmt(values: ArrayLike) -> str:
    return " ".join(repr(float(v)) for v in np.ravel(values))


def _pose(p: ArrayLike, R: np.ndarray | None = None) -> str:
    rpy = RollPitchYaw(RotationMatrix(np.eye(3) if R is None else R)).vector()
    return f"<pose>{_fmt(p)} {_fmt(rpy)}</pose>"


def _inertial(mass: float, inertia: Sequence[float] | np.ndarray, com: ArrayLike) -> str:
    ixx, iyy, izz = inertia
    return (f"<inertial>{_pose(com)}<mass>{_num(mass)}</mass><inertia><ixx>{_num(ixx)}</ixx>"
            f"<iyy>{_num(iyy)}</iyy><izz>{_num(izz)}</izz><ixy>0</ixy><ixz>0</ixz><iyz>0</iyz>"
            f"</inertia></inertial>")


def _cylinder(name: str, radius: float, length: float, z_centre: float, rgba: str) -> str:
    return (f'<visual name="{name}">{_pose([0, 0, z_centre])}<geometry><cylinder>'
            f"<radius>{_num(radius)}</radius><length>{_num(length)}</length></cylinder></geometry>"
            f"<material><diffuse>{rgba}</diffuse></material></visual>")


def make_sdf(geometry: GspGeometry) -> str:
    """The SDFormat text of ``geometry``'s closed-chain model (deterministic).

    Args:
        geometry: the platform.

    Returns:
        The SDF text.
    """
    g = geometry
    R_BL = leg_frame_rotations(g)
    r_home = g.home_leg_lengths
    p_BoBi_home = g.home_position + g.platform_points
    low, high = g.stroke_limits
    m, c, L = g.leg_section_mass, g.leg_section_com_offset, g.leg_section_length
    base_radius = 1.05 * np.max(np.linalg.norm(g.base_points[:, :2], axis=1))
    platform_radius = 1.1 * np.max(np.linalg.norm(g.platform_points[:, :2], axis=1))
    lines = [
        '<?xml version="1.0"?>',
        "<!-- Generated from the geometry by gsp_drake.model.sdf.make_sdf (gsp-drake "
        "generate-model); edit the geometry YAML, not this file. -->",
        '<sdf version="1.9" xmlns:drake="http://drake.mit.edu">',
        f'<model name="{MODEL_NAME}">',
        '<link name="base">',
        _inertial(1.0, [1.0, 1.0, 1.0], [0, 0, 0]),
        _cylinder("base_disc", base_radius, 0.02, -0.01, "0.4 0.4 0.45 1"),
        "</link>",
        '<joint name="base_weld" type="fixed"><parent>world</parent><child>base</child></joint>',
        '<link name="platform">',
        _pose(g.home_position),
        _inertial(g.platform_mass, g.platform_inertia, [0, 0, 0]),
        _cylinder("platform_disc", platform_radius, 0.02, 0.0, "0.2 0.5 0.8 1"),
        "</link>",
    ]
    for i in range(6):
        k = i + 1
        lines += [
            f'<link name="lower_{k}">',
            _pose(g.base_points[i], R_BL[i]),
            _inertial(m, g.leg_section_inertia, [0, 0, c]),
            _cylinder(f"lower_{k}_tube", 0.025, L, 0.5 * L, "0.7 0.7 0.7 1"),
            "</link>",
            f'<link name="upper_{k}">',
            _pose(p_BoBi_home[i], R_BL[i]),
            _inertial(m, g.leg_section_inertia, [0, 0, -c]),
            _cylinder(f"upper_{k}_rod", 0.015, L, -0.5 * L, "0.9 0.6 0.1 1"),
            "</link>",
            f'<joint name="universal_{k}" type="universal">',
            "<parent>base</parent>",
            f"<child>lower_{k}</child>",
            "<axis><xyz>1 0 0</xyz><limit><effort>0</effort></limit></axis>",
            "<axis2><xyz>0 1 0</xyz><limit><effort>0</effort></limit></axis2>",
            "</joint>",
            f'<joint name="prismatic_{k}" type="prismatic">',
            f"<parent>lower_{k}</parent>",
            f"<child>upper_{k}</child>",
            "<axis><xyz>0 0 1</xyz><limit>"
            f"<lower>{_num(low - r_home[i])}</lower><upper>{_num(high - r_home[i])}</upper>"
            f"<effort>{_num(g.max_leg_force)}</effort></limit></axis>",
            "</joint>",
            "<drake:ball_constraint>",
            f"<drake:ball_constraint_body_A>upper_{k}</drake:ball_constraint_body_A>",
            "<drake:ball_constraint_body_B>platform</drake:ball_constraint_body_B>",
            "<drake:ball_constraint_p_AP>0 0 0</drake:ball_constraint_p_AP>",
            f"<drake:ball_constraint_p_BQ>{_fmt(g.platform_points[i])}"
            "</drake:ball_constraint_p_BQ>",
            "</drake:ball_constraint>",
        ]
    lines += ["</model>", "</sdf>", ""]
    return "\n".join(lines)


def write_sdf(geometry: GspGeometry, path: str | Path) -> Path:
    """Writes ``make_sdf``'s text to ``path`` (atomically).

    Args:
        geometry: the platform.
        path: the SDF file to write.

    Returns:
        The path written.
    """
    files.write_text(path, make_sdf(geometry))
    return Path(path)
