"""Kinematic calibration from a measurement file (``gsp_drake.calibration.model`` does the
mathematics), its pose planning and its measurement simulation: ``calibrate_measurements``,
``write_pose_plan`` and ``write_simulated_measurements``, which ``gsp-drake calibrate``,
``calibrate plan`` and ``calibrate simulate`` call.

The measurement and poses files are ``gsp_drake.calibration.files``'. It writes
``DIR/calibrated.yaml``, a geometry file (the nominal's fields, with the identified joint
centres and ``leg_reading_offsets``), ``DIR/report.md``, the parameters with their change and
standard deviation, the identifiability, the residuals before and after, the held-out
validation and the predicted pose error over the workspace, and ``DIR/calibration.png``, its
figures.
"""

import dataclasses
import time
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from numpy.typing import ArrayLike

from gsp_drake import files
from gsp_drake.calibration import model as calibration
from gsp_drake.calibration import plan as planning
from gsp_drake.calibration.files import (
    load_geometry,
    read_measurements,
    read_poses,
    write_measurements,
    write_poses,
)
from gsp_drake.errors import RunFailedError, refusing, shorten
from gsp_drake.geometry import GspGeometry
from gsp_drake.kinematics.rotations import rotation_angle_between
from gsp_drake.kinematics.workspace import Workspace, sample_poses

# Bounds that keep a command to seconds and megabytes (a 30-pose calibration is the use).
MAX_PLAN_POSES = 500
MAX_CANDIDATES = 20_000
DEFAULT_HOLDOUT = 0.2
# Poses whose orientations all lie within this angle (rad) of the first are "at one
# orientation": the joint pairs' common translations (18 directions) cannot be identified.
MIN_ORIENTATION_SPREAD = 1e-3
# A measured reading this far (m) from what the nominal geometry predicts at the measured pose
# is no calibration error (millimetres) but another mistake: units, leg order, frames.
MAX_NOMINAL_RESIDUAL = 0.05
# The predicted pose error is evaluated over this many poses of the operating workspace.
PREDICTION_POSES = 500
MIN_FIT_POSES = calibration.MIN_POSES
# Fewer distinct poses than this are refused (and ``calibrate plan`` plans at least this many):
# 7 parameters per leg need MIN_FIT_POSES fitted poses, and a 20 % hold-out of 10 leaves 8.
MIN_DISTINCT_POSES = 10
# Two poses closer than both of these are one pose measured twice (repeated measurements of a
# pose differ by the instrument's noise, ~10 µm and ~20 µrad; planned poses by centimetres and
# degrees): a repeat tells the fit nothing new, and held out it would validate on a copy.
SAME_POSE_POSITION = 1e-3  # m
SAME_POSE_ORIENTATION = 1e-3  # rad
# A warning when a parameter's predicted standard deviation exceeds this many times the stated
# measurement noise: the poses span too little of the workspace to tell the parameters apart.
WEAK_SPAN_FACTOR = 10.0
# The largest build errors ``calibrate simulate --build-errors`` draws (m): a built platform
# differs from its drawing by millimetres.
MAX_BUILD_ERROR = 0.01


# ---------------------------------------------------------------------------- checks


def check_measurements(measurements: calibration.Measurements, nominal: GspGeometry, *,
                       holdout: float = DEFAULT_HOLDOUT,
                       path: str = "the measurements") -> None:
    """Refuses, by name, measurements that cannot calibrate: too few poses for the
    identifiable parameters once ``holdout`` of them is set aside, poses all at one
    orientation, or readings the nominal geometry misses by more than
    ``MAX_NOMINAL_RESIDUAL`` (units, leg order or frames)."""
    count = len(measurements)
    repeats = repeated_poses(measurements)
    distinct = count - len(np.unique(repeats[:, 0])) if len(repeats) else count
    if distinct < MIN_DISTINCT_POSES:
        raise ValueError(
            f"{path}: {distinct} distinct poses (of {count} rows): at least "
            f"{MIN_DISTINCT_POSES} are needed (42 parameters, 7 per leg, with residuals to "
            f"spare and poses to hold out); poses within {SAME_POSE_POSITION * 1e3:g} mm and "
            f"{SAME_POSE_ORIENTATION * 1e3:g} mrad count as one (gsp-drake calibrate plan)")
    if len(repeats):
        later, earlier = repeats[0]
        gap = _pose_gap(measurements, later, earlier)
        raise ValueError(
            f"{path}: pose {later + 1} (t = {measurements.times[later]:g}) repeats pose "
            f"{earlier + 1} (t = {measurements.times[earlier]:g}) ({gap}; "
            f"{len(np.unique(repeats[:, 0]))} of the {count} rows repeat an earlier pose): "
            f"give each pose once (within {SAME_POSE_POSITION * 1e3:g} mm and "
            f"{SAME_POSE_ORIENTATION * 1e3:g} mrad it is the same pose; average repeated "
            "readings first): a repeat adds no information and, held out, validates on a copy "
            "of a fitted pose")
    held = holdout_count(count, holdout)
    fitted = count - held
    if fitted < MIN_FIT_POSES:
        enough = next(n for n in range(MIN_FIT_POSES, 10 ** 6)
                      if n - holdout_count(n, holdout) >= MIN_FIT_POSES)
        raise ValueError(
            f"{path}: {count} poses, {fitted} of them fitted ({held} held out): too few for "
            f"the 42 parameters (7 per leg: each leg needs at least {MIN_FIT_POSES} fitted "
            f"poses to have residuals to spare); measure at least {enough} poses")
    spread = calibration.orientation_spread(measurements.quaternions)
    if spread < MIN_ORIENTATION_SPREAD:
        raise ValueError(
            f"{path}: the poses are all at one orientation (the largest rotation from the "
            f"first is {spread:.3g} rad, below {MIN_ORIENTATION_SPREAD:g} rad): a common "
            "translation of each leg's joint pair then changes no residual (18 parameter "
            "combinations unidentifiable); measure at rotated poses (gsp-drake calibrate plan)")
    residual = calibration.residuals(calibration.parameters_of(nominal), measurements)
    k, i = np.unravel_index(np.argmax(np.abs(residual)), residual.shape)
    if abs(residual[k, i]) > MAX_NOMINAL_RESIDUAL:
        raise ValueError(
            f"{path}, pose {k + 1} (t = {measurements.times[k]:g}): leg {i + 1} reads "
            f"{measurements.readings[k, i]:.6g} m where the nominal geometry gives "
            f"{measurements.readings[k, i] + residual[k, i]:.6g} m at the measured pose "
            f"({abs(residual[k, i]):.3g} m apart, more than the {MAX_NOMINAL_RESIDUAL:g} m a "
            "built platform can differ by): check units (m), the leg order, the frames and "
            "the nominal geometry's leg_reading_offsets")


def repeated_poses(measurements: calibration.Measurements) -> np.ndarray:
    """The pairs (later, earlier) (n, 2) of poses within ``SAME_POSE_POSITION`` and
    ``SAME_POSE_ORIENTATION`` of each other, sorted (the first the earliest repeat)."""
    from scipy.spatial import cKDTree

    q = measurements.quaternions * np.where(measurements.quaternions[:, :1] < 0, -1.0, 1.0)
    # Near a pose, the rotation angle is 2 |Δq|: scaled, both tolerances are 1 and the pairs
    # within both lie within √2 (the exact test follows).
    points = np.column_stack([measurements.positions / SAME_POSE_POSITION,
                              2.0 * q / SAME_POSE_ORIENTATION])
    pairs = np.array(sorted(cKDTree(points).query_pairs(np.sqrt(2.0))), int).reshape(-1, 2)
    if not len(pairs):
        return pairs
    i, j = pairs[:, 0], pairs[:, 1]
    gap = np.linalg.norm(measurements.positions[i] - measurements.positions[j], axis=1)
    angle = rotation_angle_between(measurements.quaternions[i],
                                               measurements.quaternions[j])
    same = pairs[(gap < SAME_POSE_POSITION) & (angle < SAME_POSE_ORIENTATION)][:, ::-1]
    return same[np.lexsort((same[:, 1], same[:, 0]))]


def _pose_gap(measurements: calibration.Measurements, k: int, j: int) -> str:
    """How far apart poses k and j are, in µm and µrad."""
    gap = float(np.linalg.norm(measurements.positions[k] - measurements.positions[j]))
    angle = float(rotation_angle_between(measurements.quaternions[k],
                                                     measurements.quaternions[j]))
    return f"{gap * 1e6:.1f} µm and {angle * 1e6:.1f} µrad apart"


def holdout_count(count: int, holdout: float) -> int:
    """How many of ``count`` poses validate: round(holdout x count), at least 1 if holdout > 0."""
    if not 0 <= holdout < 1:
        raise ValueError(f"`holdout` must be in [0, 1), got {holdout}")
    return 0 if holdout == 0 else max(1, int(round(holdout * count)))


def split(count: int, holdout: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """(fit index, held-out index), the held-out poses drawn at random (seeded)."""
    held = np.sort(np.random.default_rng(seed).choice(count, holdout_count(count, holdout),
                                                      replace=False))
    return np.setdiff1d(np.arange(count), held), held


def noise_model(geometry: GspGeometry, pose_std: float | None = None,
                orientation_std: float | None = None,
                reading_std: float | None = None) -> calibration.NoiseModel | None:
    """The noise model of the options (None: none given, residuals weighed alike). The
    orientation error defaults to ``NoiseModel.default_orientation_std`` of the position's."""
    if pose_std is None and orientation_std is None and reading_std is None:
        return None
    if orientation_std is None and pose_std is not None:
        orientation_std = calibration.NoiseModel.default_orientation_std(pose_std, geometry)
    try:
        return calibration.NoiseModel(position_std=pose_std or 0.0,
                                      orientation_std=orientation_std or 0.0,
                                      reading_std=reading_std or 0.0)
    except ValueError:
        raise ValueError("`orientation_std` alone leaves some residual combination without "
                         "noise: give `pose_std` or `reading_std` as well") from None


# ---------------------------------------------------------------------------- the study


@dataclasses.dataclass
class CalibrationStudy:
    """A calibration with its held-out validation and workspace prediction."""

    result: calibration.Calibration
    measurements: calibration.Measurements
    fit_index: np.ndarray
    holdout_index: np.ndarray
    validation: dict  # held-out FK pose errors and leg residuals, before and after
    prediction: dict  # over the operating workspace: figures (RMS, max)
    fit_seconds: float
    study_seconds: float


def _rms(values: ArrayLike) -> float:
    values = np.asarray(values, float)
    return float(np.sqrt(np.mean(values ** 2))) if values.size else float("nan")


def _maximum(values: ArrayLike) -> float:
    values = np.asarray(values, float)
    return float(np.max(np.abs(values))) if values.size else float("nan")


def validate(result: calibration.Calibration, nominal: GspGeometry,
             held: calibration.Measurements) -> dict:
    """The held-out poses before (nominal) and after (calibrated): FK of their readings
    against their measured poses, and their leg residuals."""
    out: dict[str, Any] = {"poses": len(held)}
    if not len(held):
        return out
    for label, geometry, theta in (("before", nominal, result.nominal),
                                   ("after", result.geometry, result.theta)):
        position, orientation = calibration.fk_pose_errors(geometry, held)
        solved = np.isfinite(position)
        out[label] = {
            "position_m": position, "orientation_rad": orientation,
            "fk_failures": int((~solved).sum()),
            "position_rms_m": _rms(position[solved]),
            "position_max_m": _maximum(position[solved]),
            "orientation_rms_rad": _rms(orientation[solved]),
            "orientation_max_rad": _maximum(orientation[solved]),
            "residual_rms_m": _rms(calibration.residuals(theta, held)),
            "residual_max_m": _maximum(calibration.residuals(theta, held))}
    return out


def prediction_workspace(geometry: GspGeometry) -> Workspace:
    """The operating workspace ``Workspace()`` (where the initializers are trained), its
    condition-number limit raised to twice the home pose's where home's exceeds half of it:
    a platform whose home is near that limit (an accepted geometry: up to 1e4) keeps the
    poses about home."""
    workspace = Workspace()
    return dataclasses.replace(workspace, max_condition=max(
        workspace.max_condition, 2.0 * geometry.home_condition_number))


def predict(result: calibration.Calibration, workspace: Workspace | None = None,
            poses: int = PREDICTION_POSES, seed: int = 0,
            measured: calibration.Measurements | None = None) -> dict:
    """The predicted pose error after calibration (standard deviation from the parameter
    covariance) and the nominal geometry's error (first order), over ``poses`` poses of the
    operating ``workspace`` (default ``prediction_workspace``). Where that workspace holds
    no admissible pose of the platform (its legs beyond the stroke there), over the
    ``measured`` poses instead (``"where"`` says which)."""
    workspace = workspace or prediction_workspace(result.geometry)
    try:
        P, Q = sample_poses(result.geometry, workspace, poses, np.random.default_rng(seed))
        where = "workspace"
    except ValueError:
        if measured is None:
            raise
        P, Q, poses, where = measured.positions, measured.quaternions, len(measured), \
            "measured poses"
    errors = calibration.predicted_pose_errors(result, P, Q)
    out = {"poses": poses, "where": where, "workspace": dataclasses.asdict(workspace)}
    for key, values in errors.items():
        out[f"{key}_rms"] = _rms(values)
        out[f"{key}_max"] = _maximum(values)
    return out


def run_study(nominal: GspGeometry, measurements: calibration.Measurements, *,
              noise: calibration.NoiseModel | None = None, holdout: float = DEFAULT_HOLDOUT,
              seed: int = 0, tolerance: float = calibration.RELATIVE_SINGULAR_TOLERANCE
              ) -> CalibrationStudy:
    """Splits off the held-out poses, fits the rest (``calibration.calibrate``), validates on
    the held-out ones and predicts the pose error over the workspace."""
    start = time.perf_counter()
    fit, held = split(len(measurements), holdout, seed)
    repeats = repeated_poses(measurements)
    copies = repeats[np.isin(repeats[:, 0], held) != np.isin(repeats[:, 1], held)]
    if len(copies):
        k, j = copies[0]
        raise ValueError(f"held-out pose {k + 1} repeats fitted pose {j + 1} "
                         f"({_pose_gap(measurements, k, j)}): the held-out poses must be "
                         "distinct from the fitted ones")
    result = calibration.calibrate(nominal, measurements.subset(fit), noise=noise,
                                   tolerance=tolerance)
    fitted = time.perf_counter()
    validation = validate(result, nominal, measurements.subset(held))
    prediction = predict(result, measured=measurements.subset(fit))
    return CalibrationStudy(result, measurements, fit, held, validation, prediction,
                            fitted - start, time.perf_counter() - start)


def weak_span_warning(result: calibration.Calibration) -> str | None:
    """A warning line when the predicted parameter standard deviations (their RMS over the
    42) exceed ``WEAK_SPAN_FACTOR`` times the stated measurement noise (the larger of the
    instrument's position error and the readings'; without a noise model, the residuals'
    RMS): the parameters count as identifiable, but their errors are the noise amplified.
    None otherwise."""
    if result.noise is not None:
        noise = max(result.noise.position_std, result.noise.reading_std)
        what = "the stated measurement noise"
    else:
        noise = float(np.sqrt(result.variance_factor))
        what = "the residuals' RMS"
    spread = _rms(result.standard_deviations)
    if not noise > 0 or spread <= WEAK_SPAN_FACTOR * noise:
        return None
    worst = int(np.argmax(result.standard_deviations))
    return (f"warning: the predicted parameter standard deviations are {spread * 1e6:.3g} µm "
            f"RMS (up to {result.standard_deviations[worst] * 1e6:.3g} µm, "
            f"{calibration.parameter_names()[worst]}), {spread / noise:.0f}x {what} "
            f"({noise * 1e6:.3g} µm): the poses span too little: `gsp-drake calibrate plan`")


# ---------------------------------------------------------------------------- outputs


def _um(value: float) -> str:
    return f"{value * 1e6:.3f}"


def _noise_text(noise: calibration.NoiseModel | None) -> str:
    if noise is None:
        return ("none given: every residual weighed alike; the covariance is scaled by the "
                "residuals' own variance")
    return (f"position {noise.position_std:g} m, orientation {noise.orientation_std:.3g} rad "
            f"(per axis), readings {noise.reading_std:g} m; residuals whitened per pose with "
            "the pose Jacobian")


def format_report(study: CalibrationStudy, *, source: str = "",
                  nominal_source: str = "Table 1") -> str:
    """report.md."""
    lines = ["# Kinematic calibration", ""]
    lines += _report_header(study, source, nominal_source)
    warning = weak_span_warning(study.result)
    if warning is not None:
        lines += [f"**{warning}**", ""]
    lines += _report_residuals(study)
    lines += _report_identifiability(study)
    lines += _report_prediction(study)
    lines += _report_parameters(study)
    return "\n".join(lines) + "\n"


def _report_header(study: CalibrationStudy, source: str, nominal_source: str) -> list[str]:
    """report.md's list: the files, the noise model, the fit."""
    r = study.result
    return [f"- measurements: {source} ({len(study.measurements)} poses: "
            f"{len(study.fit_index)} fitted, {len(study.holdout_index)} held out)",
            f"- nominal geometry: {nominal_source}",
            f"- noise model: {_noise_text(r.noise)}",
            f"- Levenberg-Marquardt: {'converged' if r.converged else 'DID NOT CONVERGE'} "
            f"in {r.iterations} iterations ({study.fit_seconds * 1e3:.1f} ms)",
            f"- variance factor s² = {r.variance_factor:.4g} with {r.degrees_of_freedom} "
            "degrees of freedom" + (" (1 when the noise model is right)"
                                    if r.noise is not None else " m² (RMS residual "
                                    f"{np.sqrt(r.variance_factor) * 1e6:.3g} µm)"), ""]


def _report_residuals(study: CalibrationStudy) -> list[str]:
    """report.md's residuals before and after, and the held-out validation."""
    r = study.result
    lines = ["## Residuals (leg readings, µm)", "",
             "| | fit RMS | fit max | held-out RMS | held-out max |", "|---|---|---|---|---|"]
    v = study.validation
    for label, residual in (("before (nominal)", r.residuals_before),
                            ("after", r.residuals_after)):
        key = "before" if label.startswith("before") else "after"
        held = v.get(key, {})
        lines.append(f"| {label} | {_um(_rms(residual))} | {_um(_maximum(residual))} | "
                     f"{_um(held.get('residual_rms_m', np.nan))} | "
                     f"{_um(held.get('residual_max_m', np.nan))} |")
    lines += ["", "## Held-out validation", ""]
    if v["poses"]:
        lines += [f"Forward kinematics of the {v['poses']} held-out poses' readings (offsets "
                  "applied) against their measured poses (the measured pose carries the "
                  "instrument's own error):", "",
                  "| | position RMS (µm) | position max (µm) | orientation RMS (µrad) | "
                  "orientation max (µrad) | FK failures |", "|---|---|---|---|---|---|"]
        for key in ("before", "after"):
            row = v[key]
            lines.append(f"| {key} | {_um(row['position_rms_m'])} | "
                         f"{_um(row['position_max_m'])} | {_um(row['orientation_rms_rad'])} | "
                         f"{_um(row['orientation_max_rad'])} | {row['fk_failures']} |")
    else:
        lines.append("No pose held out (holdout 0).")
    return lines


def _report_identifiability(study: CalibrationStudy) -> list[str]:
    """report.md's identifiability: the SVD, the unidentifiable and the weakest directions."""
    found = study.result.identifiability
    lines = ["", "## Identifiability", "",
             f"SVD of the identification Jacobian at the solution (m per m, {len(study.fit_index)}"
             f" poses): {found.rank} of 42 parameter combinations identifiable (singular value "
             f"at least {found.tolerance:g} of the largest); condition number "
             f"{found.condition_number:.4g} (identifiable part "
             f"{found.identifiable_condition_number:.4g}); observability index O1 = "
             f"{found.observability_index:.4g} (Borm & Menq).", ""]
    if found.unidentifiable:
        lines += ["Unidentifiable directions (kept at their nominal values, not fitted):", ""]
        lines += [f"- {d.sentence}: relative singular value {d.relative_singular_value:.2e}"
                  for d in found.unidentifiable]
        lines.append("")
    else:
        lines += ["Every parameter is identifiable from these poses.", ""]
    lines += ["Least-determined identifiable combinations:", "",
              "| combination | relative singular value | std (µm) |", "|---|---|---|"]
    lines += [f"| {d.sentence} | {d.relative_singular_value:.2e} | "
              f"{_um(d.standard_deviation)} |" for d in found.weakest]
    return lines


def _report_prediction(study: CalibrationStudy) -> list[str]:
    """report.md's predicted pose error over the operating workspace."""
    p = study.prediction
    w = p["workspace"]
    where = (f"Over {p['poses']} poses of the operating workspace (±{w['translation_xy']:g} m "
             f"in x, y, ±{w['translation_z']:g} m in z, ±{w['rotation_deg']:g}°, leg Jacobian "
             f"condition number up to {w['max_condition']:.4g})"
             if p.get("where", "workspace") == "workspace" else
             f"Over the {p['poses']} fitted poses (the operating workspace, ±"
             f"{w['translation_xy']:g} m, ±{w['translation_z']:g} m, ±{w['rotation_deg']:g}°, "
             "holds no admissible pose of this platform)")
    return ["", "## Predicted pose error over the workspace", "",
            f"{where}, first order in the parameters:", "",
            "| | position RMS (µm) | position max (µm) | orientation RMS (µrad) | "
            "orientation max (µrad) |", "|---|---|---|---|---|",
            f"| nominal geometry's error | {_um(p['position_error_before_m_rms'])} | "
            f"{_um(p['position_error_before_m_max'])} | "
            f"{_um(p['orientation_error_before_rad_rms'])} | "
            f"{_um(p['orientation_error_before_rad_max'])} |",
            f"| after calibration (std) | {_um(p['position_std_after_m_rms'])} | "
            f"{_um(p['position_std_after_m_max'])} | "
            f"{_um(p['orientation_std_after_rad_rms'])} | "
            f"{_um(p['orientation_std_after_rad_max'])} |", "",
            "The standard deviation leaves out the unidentifiable directions (if any), kept "
            "at nominal: over the measured poses they barely change the readings, but where "
            "the workspace reaches beyond those poses their error (up to the drawing's "
            "tolerance) adds to it.", ""]


def _report_parameters(study: CalibrationStudy) -> list[str]:
    """report.md's table of the 42 parameters."""
    r = study.result
    identifiable = r.identifiability.parameter_identifiable()
    lines = ["## Parameters", "",
             "Joint centres: base points in B, platform points in P; leg offsets: true length "
             "= reading + offset. Standard deviations from the residuals (for a parameter "
             "marked partly: of its identifiable part, the unidentifiable directions held "
             "at nominal).", "",
             "| parameter | nominal (m) | calibrated (m) | change (µm) | std (µm) | "
             "identifiable |", "|---|---|---|---|---|---|"]
    for j, name in enumerate(calibration.parameter_names()):
        lines.append(f"| {name} | {r.nominal[j]:.7f} | {r.theta[j]:.9f} | "
                     f"{r.change[j] * 1e6:+.3f} | {_um(r.standard_deviations[j])} | "
                     f"{'yes' if identifiable[j] else 'partly (see above)'} |")
    return lines


def calibrated_yaml(study: CalibrationStudy, source: str = "") -> str:
    """calibrated.yaml: the geometry schema, readable by GspGeometry.from_yaml."""
    header = (f"# Calibrated by gsp-drake calibrate from {source} "
              f"({len(study.fit_index)} poses fitted); see report.md beside it.\n"
              "# leg_reading_offsets: true leg length = reading + offset (m).\n")
    return header + yaml.safe_dump(study.result.geometry.to_dict(), sort_keys=False,
                                   default_flow_style=None, width=100)


def plot_study(study: CalibrationStudy, path: str | Path) -> None:
    """calibration.png: residuals per pose, parameter changes with 2σ bars, the singular
    values, the held-out pose errors."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    r = study.result
    fig, axes = plt.subplots(2, 2, figsize=(13, 8.5))
    ax = axes[0, 0]
    fit = np.arange(len(study.fit_index))
    for residual, label, colour in ((r.residuals_before, "before (nominal)", "tab:red"),
                                    (r.residuals_after, "after", "tab:blue")):
        ax.semilogy(fit + 1, np.sqrt(np.mean(residual ** 2, axis=1)) + 1e-18, "o-", ms=3,
                    color=colour, label=label)
    ax.set_xlabel("fitted pose")
    ax.set_ylabel("RMS leg residual (m)")
    ax.set_title("residuals of the fitted poses")
    ax.legend()
    ax = axes[0, 1]
    index = np.arange(calibration.PARAMETER_COUNT)
    ax.errorbar(index, r.change * 1e3, yerr=2e3 * r.standard_deviations, fmt="o", ms=3,
                capsize=2)
    for leg in range(1, 6):
        ax.axvline(leg * calibration.PARAMETERS_PER_LEG - 0.5, color="0.85", lw=0.8)
    ax.set_xticks(index[3::7], [f"leg {i}" for i in range(1, 7)])
    ax.set_ylabel("change from nominal (mm), ±2σ")
    ax.set_title("parameters (per leg: a xyz, b xyz, offset)")
    ax = axes[1, 0]
    s = r.identifiability.singular_values
    ax.semilogy(np.arange(1, len(s) + 1), np.maximum(s, 1e-20), "o-", ms=3)
    ax.axhline(r.identifiability.tolerance * s[0], color="tab:red", ls="--",
               label="identifiable above")
    ax.set_xlabel("singular value index")
    ax.set_ylabel("singular value (m/m)")
    ax.set_title(f"identification Jacobian: rank {r.identifiability.rank}/42, O1 "
                 f"{r.identifiability.observability_index:.3g}")
    ax.legend()
    ax = axes[1, 1]
    v = study.validation
    if v["poses"]:
        held = np.arange(1, v["poses"] + 1)
        width = 0.4
        ax.bar(held - width / 2, np.nan_to_num(v["before"]["position_m"]), width,
               color="tab:red", label="before (nominal)")
        ax.bar(held + width / 2, np.nan_to_num(v["after"]["position_m"]), width,
               color="tab:blue", label="after")
        ax.set_yscale("log")
        ax.axhline(study.prediction["position_std_after_m_rms"], color="k", ls=":",
                   label="predicted std over the workspace (RMS)")
        if r.noise is not None and r.noise.position_std > 0:
            ax.axhline(np.sqrt(3) * r.noise.position_std, color="0.5", ls="--",
                       label="the instrument's own position error (√3 σ)")
        ax.set_xlabel("held-out pose")
        ax.set_ylabel("FK position error (m)")
        ax.legend(fontsize=8)
    else:
        ax.text(0.5, 0.5, "no pose held out", ha="center", va="center")
    ax.set_title("held-out validation")
    # Fixed margins: tight_layout measures every log-axis tick label (over a second here).
    fig.subplots_adjust(left=0.07, right=0.98, bottom=0.07, top=0.95, wspace=0.22,
                        hspace=0.3)
    files.save_figure(fig, path, dpi=110)
    plt.close(fig)


def write_outputs(study: CalibrationStudy, out: str | Path, *, source: str = "",
                  nominal_source: str = "Table 1") -> Path:
    """calibrated.yaml, report.md and calibration.png in ``out``; returns the folder."""
    out = Path(out)
    files.write_text(out / "calibrated.yaml", calibrated_yaml(study, source))
    files.write_text(out / "report.md", format_report(study, source=source,
                                                      nominal_source=nominal_source))
    plot_study(study, out / "calibration.png")
    return out


# ---------------------------------------------------------------------------- the entry points


def _check_seed(seed: int) -> None:
    """Refuses a seed that is no non-negative integer."""
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ValueError(f"`seed` must be a non-negative integer, got {seed!r}")


def calibrate_measurements(measurements: str | Path, *, out: str | Path,
                           geometry: str | Path | None = None, pose_std: float | None = None,
                           orientation_std: float | None = None,
                           reading_std: float | None = None, holdout: float = DEFAULT_HOLDOUT,
                           seed: int = 0,
                           tolerance: float = calibration.RELATIVE_SINGULAR_TOLERANCE
                           ) -> CalibrationStudy:
    """``gsp-drake calibrate MEASUREMENTS.csv``: the measurement file fitted against the
    nominal ``geometry`` (a YAML file; default Table 1) with the noise model of the three
    standard deviations (``noise_model``), ``holdout`` of the poses held out (drawn with
    ``seed``) and ``tolerance`` the relative singular value below which a direction is
    unidentifiable; writes calibrated.yaml, report.md and calibration.png in ``out``.
    Everything is checked first (``InputError``); a fit that gives no valid platform, or
    does not converge, ends in ``RunFailedError`` with nothing written."""
    with refusing():
        nominal = load_geometry(geometry)
        measured = read_measurements(measurements)
        noise = noise_model(nominal, pose_std, orientation_std, reading_std)
        check_measurements(measured, nominal, holdout=holdout, path=str(measurements))
        _check_seed(seed)
        if not 0 < tolerance < 1:
            raise ValueError(f"`tolerance` must be in (0, 1), got {tolerance}")
        files.writable_folder(out, "`out`")
    try:
        study = run_study(nominal, measured, noise=noise, holdout=holdout, seed=seed,
                          tolerance=tolerance)
    except calibration.IdentifiedGeometryError as error:
        raise RunFailedError(f"{shorten(str(error), 1000)}; nothing written") from None
    r = study.result
    if not r.converged:
        raise RunFailedError(f"Levenberg-Marquardt did not converge in {r.iterations} "
                             "iterations; nothing written")
    write_outputs(study, out, source=str(measurements),
                  nominal_source=str(geometry) if geometry else "Table 1")
    return study


def summary_text(study: CalibrationStudy, out: str | Path) -> str:
    """The lines ``gsp-drake calibrate`` ends with: the fit, what it could not identify, the
    held-out validation and the files in ``out``."""
    out = Path(out)
    r = study.result
    found = r.identifiability
    lines = [f"calibrated {len(study.fit_index)} poses in {study.fit_seconds * 1e3:.1f} ms: "
             f"{found.rank}/42 identifiable, condition number {found.condition_number:.4g}, "
             f"O1 {found.observability_index:.4g}; RMS residual "
             f"{_rms(r.residuals_before) * 1e6:.4g} -> {_rms(r.residuals_after) * 1e6:.4g} µm"]
    lines += [f"  unidentifiable (kept at nominal): {direction.sentence}"
              for direction in found.unidentifiable]
    v = study.validation
    if v["poses"]:
        lines.append(f"held-out ({v['poses']} poses): FK position error RMS "
                     f"{v['before']['position_rms_m'] * 1e6:.4g} -> "
                     f"{v['after']['position_rms_m'] * 1e6:.4g} µm")
    warning = weak_span_warning(r)
    if warning is not None:
        lines.append(warning)
    lines.append(f"wrote {out / 'calibrated.yaml'}, {out / 'report.md'}, "
                 f"{out / 'calibration.png'}")
    return "\n".join(lines)


def write_pose_plan(out: str | Path, *, poses: int, geometry: str | Path | None = None,
                    seed: int = 0, candidates: int = planning.PLAN_CANDIDATES,
                    translation: float = planning.PLAN_TRANSLATION,
                    rotation_deg: float = planning.PLAN_ROTATION_DEG
                    ) -> planning.PosePlan:
    """``gsp-drake calibrate plan``: ``poses`` reachable poses of maximal observability, of
    ``candidates`` drawn (with ``seed``) within ± ``translation`` of home on each axis and
    ± ``rotation_deg`` in roll, pitch and yaw, written to the poses CSV ``out``. Everything is
    checked first, the candidates' draw included (``InputError``: a box the joint limits
    leave no pose of is refused)."""
    with refusing():
        nominal = load_geometry(geometry)
        if poses < MIN_DISTINCT_POSES:
            raise ValueError(f"`poses` must be at least {MIN_DISTINCT_POSES} (7 parameters per "
                             "leg, residuals to spare and poses to hold out), got {poses}")
        if poses > MAX_PLAN_POSES or candidates > MAX_CANDIDATES:
            raise ValueError(f"`poses` {poses} / `candidates` {candidates}: at most "
                             f"{MAX_PLAN_POSES} poses of {MAX_CANDIDATES} candidates are "
                             "planned")
        if candidates < poses:
            raise ValueError(f"`candidates` ({candidates}) must be at least `poses` "
                             f"({poses})")
        _check_seed(seed)
        _check_file_out(out, "poses.csv")
        try:
            positions, quaternions = planning.candidate_poses(
                nominal, candidates, np.random.default_rng(seed), translation=translation,
                rotation_deg=rotation_deg)
        except ValueError as error:
            raise ValueError(f"`translation` {translation:g} / `rotation_deg` "
                             f"{rotation_deg:g}: {error}") from None
    plan = planning.choose_poses(nominal, poses, positions, quaternions)
    write_poses(out, plan.positions, plan.quaternions)
    return plan


def _check_file_out(out: str | Path, example: str) -> None:
    """Refuses an ``out`` that is a folder (it names the file to write: ``example`` in it,
    say) or whose folder cannot be written."""
    if Path(out).is_dir():
        raise ValueError(f"`out` {out} is a folder: give the file to write, e.g. "
                         f"{Path(out) / example}")
    files.writable_folder(Path(out).parent, "`out`'s folder")


@dataclasses.dataclass
class SimulatedMeasurements:
    """``write_simulated_measurements``'s file: its measurements, the noise added (None:
    none), the seed it was drawn with, and the platform measured (``truth_file``: where a
    platform drawn with build errors was written, else None)."""

    measurements: calibration.Measurements
    noise: calibration.NoiseModel | None
    seed: int
    truth: GspGeometry
    truth_file: Path | None = None


def truth_path(out: str | Path) -> Path:
    """Where ``calibrate simulate --build-errors`` writes the platform it drew: beside the
    measurement file, named after it (``measurements.csv`` -> ``measurements_truth.yaml``)."""
    out = Path(out)
    return out.with_name(f"{out.stem}_truth.yaml")


def _drawn_platform(nominal: GspGeometry, build_errors: tuple[float, float],
                    rng: np.random.Generator) -> GspGeometry:
    """``calibration.perturbed_geometry`` of ``nominal`` with the build errors (joint centre,
    reading offset: m, checked); ValueError naming `build_errors` otherwise."""
    values = tuple(build_errors)
    if len(values) != 2 or not all(isinstance(v, (int, float)) and not isinstance(v, bool)
                                   and np.isfinite(v) and 0 <= v <= MAX_BUILD_ERROR
                                   for v in values):
        raise ValueError(f"`build_errors` must be two numbers in [0, {MAX_BUILD_ERROR:g}] m "
                         f"(joint centres, reading offsets), got {shorten(repr(build_errors), 80)}")
    try:
        return calibration.perturbed_geometry(nominal, rng, joint_error=float(values[0]),
                                              offset_error=float(values[1]))
    except ValueError as error:
        raise ValueError(f"`build_errors` {values[0]:g}, {values[1]:g}: the drawn platform is "
                         f"not a valid geometry: {error}") from None


def write_simulated_measurements(out: str | Path, *, poses: str | Path,
                                 truth: str | Path | None = None,
                                 build_errors: tuple[float, float] | None = None,
                                 geometry: str | Path | None = None,
                                 pose_std: float | None = None,
                                 orientation_std: float | None = None,
                                 reading_std: float | None = None,
                                 seed: int = 0) -> SimulatedMeasurements:
    """``gsp-drake calibrate simulate``: the measurement file ``out`` a known platform gives
    at the poses of the poses CSV ``poses``, with the noise of the three standard deviations.
    The platform is ``truth`` (a geometry YAML), or one drawn with ``build_errors`` (joint
    centre, reading offset: uniform ± each, m) about the nominal ``geometry`` (default
    Table 1) and written to ``truth_path(out)`` first. One generator seeded with ``seed``
    draws the platform, then the noise. Everything is checked first (``InputError``: a pose
    beyond the platform's stroke too)."""
    with refusing():
        if (truth is None) == (build_errors is None):
            raise ValueError("give `truth` (the platform's geometry file) or `build_errors` "
                             "(to draw one), not both or neither")
        if truth is not None and geometry is not None:
            raise ValueError("`geometry` is the nominal `build_errors` are drawn about: with "
                             "`truth` it is not used")
        _check_seed(seed)
        rng = np.random.default_rng(seed)
        if build_errors is None:
            platform = load_geometry(truth)
        else:
            platform = _drawn_platform(load_geometry(geometry), build_errors, rng)
        times, positions, quaternions = read_poses(poses)
        noise = noise_model(platform, pose_std, orientation_std, reading_std)
        try:
            calibration.simulate_measurements(platform, positions, quaternions)  # the stroke
        except ValueError as error:
            raise ValueError(f"`poses` {poses}: {error}") from None
        _check_file_out(out, "measurements.csv")
    measured = calibration.simulate_measurements(platform, positions, quaternions,
                                                 noise=noise, rng=rng, times=times)
    written = None
    if build_errors is not None:
        written = truth_path(out)
        files.write_text(written, "# The platform gsp-drake calibrate simulate drew (build "
                         f"errors {build_errors[0]:g} m, {build_errors[1]:g} m, seed {seed}) "
                         f"and measured in {Path(out).name}.\n" +
                         yaml.safe_dump(platform.to_dict(), sort_keys=False,
                                        default_flow_style=None, width=100))
    write_measurements(out, measured)
    return SimulatedMeasurements(measured, noise, seed, platform, written)
