"""``gsp-drake workspace``: a platform's design figures (``gsp_drake.kinematics.design``) as
``workspace.json``, slice figures, condition-number maps with the singularity loci, and a 3D
view of the reachable translations in Meshcat (offline HTML)."""

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from gsp_drake import files
from gsp_drake.geometry import GspGeometry
from gsp_drake.kinematics import design
from gsp_drake.kinematics.poses import rpy_quaternion

LEG_STIFFNESS_N_PER_M = 1e6  # default leg stiffness (a 1 m hydraulic or ball-screw leg)


def analyse(geometry: GspGeometry, leg_stiffness: float = LEG_STIFFNESS_N_PER_M,
            capacity_poses: int = 4000, seed: int = 0
            ) -> tuple[dict[str, Any], design.WorkspaceGrid, design.WorkspaceGrid]:
    """The figures of ``workspace.json`` and the grids the figures are drawn from."""
    if not (np.isfinite(leg_stiffness) and leg_stiffness > 0):
        raise ValueError(f"leg stiffness must be positive, got {leg_stiffness}")
    translations = design.translation_grid(geometry)
    orientations = design.orientation_grid(geometry)
    home = design.pose_kinematics(geometry, geometry.home_position, geometry.home_quaternion)
    # Forces and stiffness over the reachable workspace: reachable translations at the home
    # orientation and reachable orientations at the home position, sampled.
    rng = np.random.default_rng(seed)
    t = np.stack(np.meshgrid(*translations.axes, indexing="ij"), -1)[translations.reachable]
    a = np.stack(np.meshgrid(*orientations.axes, indexing="ij"), -1)[orientations.reachable]
    t = t[rng.permutation(len(t))[:capacity_poses // 2]]
    a = a[rng.permutation(len(a))[:capacity_poses // 2]]
    positions = np.concatenate([geometry.home_position + t,
                                np.broadcast_to(geometry.home_position, (len(a), 3))])
    quaternions = np.concatenate([np.broadcast_to(geometry.home_quaternion, (len(t), 4)),
                                  rpy_quaternion(a[:, 0], a[:, 1], a[:, 2])])
    J = design.pose_kinematics(geometry, positions, quaternions).jacobian
    force, moment = design.force_capacities(J, geometry.max_leg_force)
    eigenvalues, clamped = design.psd_eigenvalues(design.stiffness_matrices(J, leg_stiffness))
    stiffness = eigenvalues[:, 0]
    weakest = int(np.argmin(force))
    singular = design.nearest_singular_pose(geometry, geometry.home_position,
                                            geometry.home_quaternion)
    warnings = _grid_warnings(geometry, translations, orientations)
    poses = f"of the {len(J)} sampled workspace poses"
    if clamped.any():
        warnings.append(
            f"min_stiffness_eigenvalue_N_per_m: at {clamped.sum()} {poses} a stiffness "
            f"eigenvalue was within round-off of zero (|lambda| <= "
            f"{design.ROUND_OFF_RELATIVE:g} lambda_max) and is reported as 0.0: the platform "
            "is singular there")
    flat = design.numerically_singular(J)
    if flat.any():
        warnings.append(f"min_force_capacity_N, min_moment_capacity_Nm: {flat.sum()} {poses} "
                        "are singular to working precision: capacity 0.0 there")
    if not singular.converged:
        warnings.append(f"nearest_singular_pose_to_home: the search did not converge to a "
                        f"singular pose (condition number {singular.condition_number:.3g} "
                        f"where it stopped; a singular one has >= "
                        f"{design.SINGULAR_SEARCH_CONDITION:g})")
    condition: float | None = singular.condition_number
    if not np.isfinite(singular.condition_number):
        condition = None  # exactly singular; JSON has no infinity
    summary = {
        "translation_volume_m3": float(translations.reachable.sum() * translations.cell_volume),
        "largest_sphere_radius_m": design.largest_sphere_radius(translations),
        "largest_box_half_widths_m": design.largest_box_half_widths(translations),
        "orientation_volume_rad3": float(orientations.reachable.sum() *
                                         orientations.cell_volume),
        "home_condition_number": float(design.condition_numbers(home.jacobian)[0]),
        "min_force_capacity_N": float(force.min()),
        "min_moment_capacity_Nm": float(moment.min()),
        "weakest_force_pose": {"position_m": positions[weakest].tolist(),
                               "quaternion_wxyz": quaternions[weakest].tolist()},
        "min_stiffness_eigenvalue_N_per_m": float(stiffness.min()),
        "max_leg_force_N": geometry.max_leg_force,
        "leg_stiffness_N_per_m": float(leg_stiffness),
        "nearest_singular_pose_to_home": {
            "position_m": singular.position.tolist(),
            "quaternion_wxyz": singular.quaternion.tolist(),
            "distance": singular.distance, "condition_number": condition},
        "grid": {"translation_half_extent_m": float(translations.axes[0][-1]),
                 "translation_points_per_axis": len(translations.axes[0]),
                 "orientation_half_extent_deg": float(np.degrees(orientations.axes[0][-1])),
                 "orientation_points_per_axis": len(orientations.axes[0]),
                 "capacity_poses": int(len(J))},
        # Figures that are bounds, round-off or count near-singular poses, each naming its
        # figure (empty for Table 1).
        "warnings": warnings,
    }
    return summary, translations, orientations


def _grid_warnings(geometry: GspGeometry, translations: design.WorkspaceGrid,
                   orientations: design.WorkspaceGrid) -> list[str]:
    """What the grid figures cannot tell: a reachable set cut by the grid's edge (its volume,
    sphere and box are lower bounds) and reachable poses near a singularity (condition number
    above ``design.SINGULAR_CONDITION``), which the volumes count."""
    warnings: list[str] = []
    for grid, figures, extent, unit, make_poses in (
            (translations, "translation_volume_m3, largest_sphere_radius_m, "
             "largest_box_half_widths_m", f"+/-{translations.axes[0][-1]:g} m", "m3",
             lambda t: (geometry.home_position + t,
                        np.broadcast_to(geometry.home_quaternion, (len(t), 4)))),
            (orientations, "orientation_volume_rad3",
             f"+/-{np.degrees(orientations.axes[0][-1]):g} deg", "rad3",
             lambda a: (np.broadcast_to(geometry.home_position, (len(a), 3)),
                        rpy_quaternion(a[:, 0], a[:, 1], a[:, 2])))):
        mask = grid.reachable
        if any(np.take(mask, side, axis=k).any() for k in range(3) for side in (0, -1)):
            warnings.append(f"{figures}: the reachable set reaches the edge of the grid "
                            f"({extent}): lower bounds")
        points = np.stack(np.meshgrid(*grid.axes, indexing="ij"), -1)[mask]
        J = design.pose_kinematics(geometry, *make_poses(points)).jacobian
        near = int(np.sum(design.condition_numbers(J) > design.SINGULAR_CONDITION))
        if near:
            name = figures.split(",")[0]
            warnings.append(f"{name}: {near} of its {len(points)} grid points "
                            f"({near * grid.cell_volume:.3g} {unit}) have a leg Jacobian "
                            f"condition number above {design.SINGULAR_CONDITION:g}: it counts "
                            "near-singular poses")
    return warnings


def write_outputs(geometry: GspGeometry, out: str | Path,
                  leg_stiffness: float = LEG_STIFFNESS_N_PER_M) -> dict[str, Any]:
    """workspace.json, the slice figures and the Meshcat view in ``out``; returns the
    summary."""
    folder = files.writable_folder(out)
    summary, translations, orientations = analyse(geometry, leg_stiffness)
    files.write_json(folder / "workspace.json", summary)
    _figures(geometry, translations, orientations, folder)
    _meshcat_view(geometry, translations, folder / "workspace.html")
    return summary


_MakePose = Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]


def _slice_conditions(geometry: GspGeometry, xs: np.ndarray, ys: np.ndarray,
                      make_pose: _MakePose) -> tuple[np.ndarray, np.ndarray]:
    X, Y = np.meshgrid(xs, ys, indexing="xy")
    positions, quaternions = make_pose(X.ravel(), Y.ravel())
    J = design.pose_kinematics(geometry, positions, quaternions).jacobian
    ok = design.reachable(geometry, positions, quaternions)
    return design.condition_numbers(J).reshape(X.shape), ok.reshape(X.shape)


def _figures(geometry: GspGeometry, translations: design.WorkspaceGrid,
             orientations: design.WorkspaceGrid, out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    home, q_home = geometry.home_position, geometry.home_quaternion
    t = translations.axes[0]
    a = orientations.axes[0]
    slices = [
        ("translation x-y (home z and orientation)", "x - x_home (m)",
         "y - y_home (m)", t, t, lambda x, y: (home + np.stack([x, y, 0 * x], -1),
                                             np.broadcast_to(q_home, (len(x), 4)))),
        ("translation x-z (home orientation)", "x - x_home (m)", "z - z_home (m)", t, t,
         lambda x, z: (home + np.stack([x, 0 * x, z], -1),
                       np.broadcast_to(q_home, (len(x), 4)))),
        ("roll-pitch (home position, yaw 0)", "roll (deg)", "pitch (deg)",
         np.degrees(a), np.degrees(a), lambda r, p: (
             np.broadcast_to(home, (len(r), 3)),
             rpy_quaternion(np.radians(r), np.radians(p), 0 * r))),
    ]
    fig, axes = plt.subplots(1, 3, figsize=(16, 4.8))
    for ax, (title, xlabel, ylabel, xs, ys, make_pose) in zip(axes, slices):
        condition, ok = _slice_conditions(geometry, xs, ys, make_pose)
        shown = np.where(ok, np.log10(np.minimum(condition, 1e6)), np.nan)
        image = ax.pcolormesh(xs, ys, shown, cmap="viridis", shading="auto",
                              vmin=np.nanmin(shown), vmax=np.nanmax(shown))
        ax.contour(xs, ys, ok.astype(float), levels=[0.5], colors="k", linewidths=1.0)
        singular = np.log10(np.minimum(condition, 1e12))
        if np.nanmax(singular) > np.log10(design.SINGULAR_CONDITION):
            ax.contour(xs, ys, singular, levels=[np.log10(design.SINGULAR_CONDITION)],
                       colors="r", linewidths=1.2, linestyles="--")
        ax.plot(0, 0, "w+", ms=10)
        ax.set(title=title, xlabel=xlabel, ylabel=ylabel, aspect="equal")
        fig.colorbar(image, ax=ax, label="log10 condition number (reachable)")
    fig.suptitle("Reachable workspace (black: its boundary) and dexterity; red dashed: "
                 f"condition number {design.SINGULAR_CONDITION:g} (singularity loci)")
    fig.tight_layout()
    files.save_figure(fig, out / "workspace_slices.png", dpi=110)
    plt.close(fig)


def _meshcat_view(geometry: GspGeometry, translations: design.WorkspaceGrid, path: Path
                  ) -> None:
    from pydrake.geometry import Meshcat, Rgba
    from pydrake.perception import BaseField, Fields, PointCloud

    t = np.stack(np.meshgrid(*translations.axes, indexing="ij"), -1)[translations.reachable]
    # The boundary shell is what the eye reads: keep points with an unreachable neighbour.
    mask = translations.reachable
    padded = np.pad(mask, 1, constant_values=False)
    inner = np.ones_like(mask)
    for axis in range(3):
        for shift in (-1, 1):
            inner &= np.roll(padded, shift, axis=axis)[1:-1, 1:-1, 1:-1]
    shell = np.stack(np.meshgrid(*translations.axes, indexing="ij"), -1)[mask & ~inner]
    points = geometry.home_position + (shell if len(shell) else t)
    cloud = PointCloud(len(points), Fields(BaseField.kXYZs))
    cloud.mutable_xyzs()[:] = points.T
    meshcat = Meshcat()
    meshcat.SetObject("/workspace/translations", cloud, point_size=0.01,
                      rgba=Rgba(0.1, 0.45, 0.9, 1.0))
    home = np.asarray(geometry.home_position)
    meshcat.SetCameraPose(camera_in_world=home + [0.8, -0.7, 0.35], target_in_world=home)
    files.write_text(path, meshcat.StaticHtml())
