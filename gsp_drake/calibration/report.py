"""``gsp-drake calibrate``: kinematic calibration from a measurement file
(``gsp_drake.calibration.model`` does the mathematics), its pose planning and its
measurement simulation.

Files: a measurement CSV has the header ``t,x,y,z,qw,qx,qy,qz,r1,...,r6`` (any column order; the
platform pose p_BoPo_B in m and R_BP's quaternion, w first, as the instrument measured them;
the six leg readings in m); a poses CSV (``plan``'s output, ``simulate``'s input) the first
eight of them. ``DIR/calibrated.yaml`` is a geometry file (the nominal's fields, with the
identified joint centres and ``leg_reading_offsets``), ``DIR/report.md`` the parameters with
their change and standard deviation, the identifiability, the residuals before and after, the
held-out validation and the predicted pose error over the workspace, ``DIR/calibration.png``
its figures.
"""

import argparse
import collections.abc
import contextlib
import csv
import dataclasses
import io
import sys
import time
from pathlib import Path

import numpy as np
import yaml

from gsp_drake import files
from gsp_drake.calibration import model as calibration
from gsp_drake.errors import shorten
from gsp_drake.geometry import GspGeometry
from gsp_drake.kinematics.poses import QUATERNION_NORM_TOLERANCE
from gsp_drake.kinematics.workspace import Workspace, sample_poses

POSE_COLUMNS = ("t", "x", "y", "z", "qw", "qx", "qy", "qz")
READING_COLUMNS = tuple(f"r{i}" for i in range(1, 7))
MEASUREMENT_COLUMNS = POSE_COLUMNS + READING_COLUMNS
MAX_CSV_BYTES = 100 * 1024 ** 2
# Bounds that keep a command to seconds and megabytes (a 30-pose calibration is the use).
MAX_POSES = 20_000  # in a measurement or poses file: a 120 000 x 42 Jacobian, 40 MB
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
FIT_COMMAND = "fit"  # the sub-command a measurement file stands for


# ---------------------------------------------------------------------------- files


def _read_csv(path, what, required, allowed):
    """The rows of a CSV whose header holds every ``required`` column and only ``allowed``
    ones, as a dict of float arrays; ValueError naming the file, row and column of anything
    else (a missing column, a non-number, NaN or inf, a ragged row)."""
    path = Path(path)
    text = files.read_input_text(path, what, MAX_CSV_BYTES)
    reader = csv.reader(io.StringIO(text))
    try:
        header = [name.strip() for name in next(reader)]
    except StopIteration:
        raise ValueError(f"{what} {path} is empty: it needs the header "
                         f"{','.join(required)}") from None
    except csv.Error as error:
        raise ValueError(f"{what} {path}: malformed CSV ({error})") from None
    duplicated = sorted({name for name in header if header.count(name) > 1})
    if duplicated:
        raise ValueError(f"{what} {path}: column {duplicated[0]!r} appears more than once")
    missing = [name for name in required if name not in header]
    if missing:
        raise ValueError(f"{what} {path}: missing column {missing[0]!r} (the header must "
                         f"hold {','.join(required)})")
    unknown = [name for name in header if name not in allowed]
    if unknown:
        raise ValueError(f"{what} {path}: unknown column {shorten(unknown[0], 40)!r} (the "
                         f"header holds {','.join(required)})")
    rows = []
    try:
        for line, row in enumerate(reader, start=2):
            if not row or all(not cell.strip() for cell in row):
                continue  # blank lines
            if len(row) != len(header):
                raise ValueError(f"{what} {path}, line {line}: {len(row)} values for the "
                                 f"{len(header)} columns")
            values = []
            for name, cell in zip(header, row):
                try:
                    value = float(cell)
                except ValueError:
                    raise ValueError(f"{what} {path}, line {line}, column {name}: "
                                     f"{shorten(cell.strip(), 40)!r} is not a number") from None
                if not np.isfinite(value):
                    raise ValueError(f"{what} {path}, line {line}, column {name} = "
                                     f"{cell.strip()}: must be finite")
                values.append(value)
            rows.append(values)
            if len(rows) > MAX_POSES:
                raise ValueError(f"{what} {path}: more than {MAX_POSES} poses (rows), the "
                                 "most a file may have")
    except csv.Error as error:
        raise ValueError(f"{what} {path}: malformed CSV ({error})") from None
    if not rows:
        raise ValueError(f"{what} {path} has a header but no data rows")
    table = np.array(rows, float)
    return {name: table[:, header.index(name)] for name in header}


def _unit_quaternions(columns, what, path):
    q = np.column_stack([columns[name] for name in ("qw", "qx", "qy", "qz")])
    norm = np.linalg.norm(q, axis=1)
    bad = np.flatnonzero(np.abs(norm - 1.0) > QUATERNION_NORM_TOLERANCE)
    if bad.size:
        k = bad[0]
        raise ValueError(f"{what} {path}, line {k + 2}: the quaternion (qw, qx, qy, qz) has "
                         f"norm {norm[k]:.9g}, not 1 within {QUATERNION_NORM_TOLERANCE:g}")
    return q / norm[:, None]


def read_measurements(path) -> calibration.Measurements:
    """A measurement CSV (``MEASUREMENT_COLUMNS``); ValueError naming what is wrong."""
    what = "measurement file"
    columns = _read_csv(path, what, MEASUREMENT_COLUMNS, MEASUREMENT_COLUMNS)
    return calibration.Measurements(
        positions=np.column_stack([columns[n] for n in "xyz"]),
        quaternions=_unit_quaternions(columns, what, path),
        readings=np.column_stack([columns[n] for n in READING_COLUMNS]),
        times=columns["t"])


def read_poses(path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(times, positions, quaternions) of a poses CSV (``POSE_COLUMNS``; reading columns, as
    in a measurement file, are allowed and ignored)."""
    what = "poses file"
    columns = _read_csv(path, what, POSE_COLUMNS, MEASUREMENT_COLUMNS)
    return (columns["t"], np.column_stack([columns[n] for n in "xyz"]),
            _unit_quaternions(columns, what, path))


def _csv_text(header, rows):
    lines = [",".join(header)]
    lines += [",".join(repr(float(v)) for v in row) for row in rows]
    return "\n".join(lines) + "\n"


def write_poses(path, positions, quaternions, times=None) -> None:
    times = np.arange(len(positions), dtype=float) if times is None else times
    files.write_text(path, _csv_text(POSE_COLUMNS, np.column_stack([times, positions,
                                                                     quaternions])))


def write_measurements(path, measurements: calibration.Measurements) -> None:
    files.write_text(path, _csv_text(MEASUREMENT_COLUMNS, np.column_stack([
        measurements.times, measurements.positions, measurements.quaternions,
        measurements.readings])))


def load_geometry(path) -> GspGeometry:
    return GspGeometry.from_yaml(path) if path else GspGeometry.default()


# ---------------------------------------------------------------------------- checks


def check_measurements(measurements: calibration.Measurements, nominal: GspGeometry, *,
                       holdout=DEFAULT_HOLDOUT, path="the measurements") -> None:
    """Refuses, by name, measurements that cannot calibrate: too few poses for the
    identifiable parameters once ``holdout`` of them is set aside, poses all at one
    orientation, or readings the nominal geometry misses by more than
    ``MAX_NOMINAL_RESIDUAL`` (units, leg order or frames)."""
    count = len(measurements)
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


def holdout_count(count: int, holdout: float) -> int:
    """How many of ``count`` poses validate: round(holdout x count), at least 1 if holdout > 0."""
    if not 0 <= holdout < 1:
        raise ValueError(f"--holdout must be in [0, 1), got {holdout}")
    return 0 if holdout == 0 else max(1, int(round(holdout * count)))


def split(count: int, holdout: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """(fit index, held-out index), the held-out poses drawn at random (seeded)."""
    held = np.sort(np.random.default_rng(seed).choice(count, holdout_count(count, holdout),
                                                      replace=False))
    return np.setdiff1d(np.arange(count), held), held


def noise_model(geometry: GspGeometry, pose_std=None, orientation_std=None,
                reading_std=None) -> calibration.NoiseModel | None:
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
        raise ValueError("--orientation-std alone leaves some residual combination without "
                         "noise: give --pose-std or --reading-std as well") from None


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


def _rms(values):
    values = np.asarray(values, float)
    return float(np.sqrt(np.mean(values ** 2))) if values.size else float("nan")


def _maximum(values):
    values = np.asarray(values, float)
    return float(np.max(np.abs(values))) if values.size else float("nan")


def validate(result: calibration.Calibration, nominal: GspGeometry,
             held: calibration.Measurements) -> dict:
    """The held-out poses before (nominal) and after (calibrated): FK of their readings
    against their measured poses, and their leg residuals."""
    out = {"poses": len(held)}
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


def predict(result: calibration.Calibration, workspace=None, poses=PREDICTION_POSES,
            seed=0) -> dict:
    """The predicted pose error after calibration (standard deviation from the parameter
    covariance) and the nominal geometry's error (first order), over ``poses`` poses of the
    operating ``workspace`` (default ``Workspace()``, where the initializers are trained)."""
    workspace = workspace or Workspace()
    P, Q = sample_poses(result.geometry, workspace, poses, np.random.default_rng(seed))
    errors = calibration.predicted_pose_errors(result, P, Q)
    out = {"poses": poses, "workspace": dataclasses.asdict(workspace)}
    for key, values in errors.items():
        out[f"{key}_rms"] = _rms(values)
        out[f"{key}_max"] = _maximum(values)
    return out


def run_study(nominal: GspGeometry, measurements: calibration.Measurements, *,
              noise=None, holdout=DEFAULT_HOLDOUT, seed=0,
              tolerance=calibration.RELATIVE_SINGULAR_TOLERANCE) -> CalibrationStudy:
    """Splits off the held-out poses, fits the rest (``calibration.calibrate``), validates on
    the held-out ones and predicts the pose error over the workspace."""
    start = time.perf_counter()
    fit, held = split(len(measurements), holdout, seed)
    result = calibration.calibrate(nominal, measurements.subset(fit), noise=noise,
                                   tolerance=tolerance)
    fitted = time.perf_counter()
    validation = validate(result, nominal, measurements.subset(held))
    prediction = predict(result)
    return CalibrationStudy(result, measurements, fit, held, validation, prediction,
                            fitted - start, time.perf_counter() - start)


# ---------------------------------------------------------------------------- outputs


def _um(value):
    return f"{value * 1e6:.3f}"


def _noise_text(noise):
    if noise is None:
        return ("none given: every residual weighed alike; the covariance is scaled by the "
                "residuals' own variance")
    return (f"position {noise.position_std:g} m, orientation {noise.orientation_std:.3g} rad "
            f"(per axis), readings {noise.reading_std:g} m; residuals whitened per pose with "
            "the pose Jacobian")


def format_report(study: CalibrationStudy, *, source="", nominal_source="Table 1") -> str:
    """report.md."""
    r = study.result
    found = r.identifiability
    names = calibration.parameter_names()
    identifiable = found.parameter_identifiable()
    lines = ["# Kinematic calibration", ""]
    lines += [f"- measurements: {source} ({len(study.measurements)} poses: "
              f"{len(study.fit_index)} fitted, {len(study.holdout_index)} held out)",
              f"- nominal geometry: {nominal_source}",
              f"- noise model: {_noise_text(r.noise)}",
              f"- Levenberg-Marquardt: {'converged' if r.converged else 'DID NOT CONVERGE'} "
              f"in {r.iterations} iterations ({study.fit_seconds * 1e3:.1f} ms)",
              f"- variance factor s² = {r.variance_factor:.4g} with {r.degrees_of_freedom} "
              "degrees of freedom" + (" (1 when the noise model is right)"
                                      if r.noise is not None else " m² (RMS residual "
                                      f"{np.sqrt(r.variance_factor) * 1e6:.3g} µm)"), ""]
    lines += ["## Residuals (leg readings, µm)", "",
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
        lines.append("No pose held out (--holdout 0).")
    lines += ["", "## Identifiability", "",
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
    p = study.prediction
    w = p["workspace"]
    lines += ["", "## Predicted pose error over the workspace", "",
              f"Over {p['poses']} poses of the operating workspace (±{w['translation_xy']:g} m "
              f"in x, y, ±{w['translation_z']:g} m in z, ±{w['rotation_deg']:g}°), first order "
              "in the parameters:", "",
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
    lines += ["## Parameters", "",
              "Joint centres: base points in B, platform points in P; leg offsets: true length "
              "= reading + offset. Standard deviations from the residuals (for a parameter "
              "marked partly: of its identifiable part, the unidentifiable directions held "
              "at nominal).", "",
              "| parameter | nominal (m) | calibrated (m) | change (µm) | std (µm) | "
              "identifiable |", "|---|---|---|---|---|---|"]
    for j, name in enumerate(names):
        lines.append(f"| {name} | {r.nominal[j]:.7f} | {r.theta[j]:.9f} | "
                     f"{r.change[j] * 1e6:+.3f} | {_um(r.standard_deviations[j])} | "
                     f"{'yes' if identifiable[j] else 'partly (see above)'} |")
    return "\n".join(lines) + "\n"


def calibrated_yaml(study: CalibrationStudy, source="") -> str:
    """calibrated.yaml: the geometry schema, readable by GspGeometry.from_yaml."""
    header = (f"# Calibrated by gsp-drake calibrate from {source} "
              f"({len(study.fit_index)} poses fitted); see report.md beside it.\n"
              "# leg_reading_offsets: true leg length = reading + offset (m).\n")
    return header + yaml.safe_dump(study.result.geometry.to_dict(), sort_keys=False,
                                   default_flow_style=None, width=100)


def plot_study(study: CalibrationStudy, path) -> None:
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


def write_outputs(study: CalibrationStudy, out, *, source="",
                  nominal_source="Table 1") -> Path:
    out = Path(out)
    files.write_text(out / "calibrated.yaml", calibrated_yaml(study, source))
    files.write_text(out / "report.md", format_report(study, source=source,
                                                      nominal_source=nominal_source))
    plot_study(study, out / "calibration.png")
    return out


# ---------------------------------------------------------------------------- the command


@dataclasses.dataclass
class _CalibrateJob:
    nominal: GspGeometry
    measurements: calibration.Measurements
    noise: calibration.NoiseModel | None
    args: argparse.Namespace


def check_calibrate(args) -> _CalibrateJob:
    """Every check of ``gsp-drake calibrate MEASUREMENTS.csv`` (ValueError naming what)."""
    nominal = load_geometry(args.geometry)
    measurements = read_measurements(args.measurements)
    noise = noise_model(nominal, args.pose_std, args.orientation_std, args.reading_std)
    check_measurements(measurements, nominal, holdout=args.holdout, path=args.measurements)
    if not 0 < args.tolerance < 1:
        raise ValueError(f"--tolerance must be in (0, 1), got {args.tolerance}")
    files.writable_folder(args.out)
    return _CalibrateJob(nominal, measurements, noise, args)


def run_calibrate(job: _CalibrateJob) -> None:
    args = job.args
    try:
        study = run_study(job.nominal, job.measurements, noise=job.noise,
                          holdout=args.holdout, seed=args.seed, tolerance=args.tolerance)
    except calibration.IdentifiedGeometryError as error:
        print(f"gsp-drake: calibrate: {shorten(str(error), 1000)}; nothing written",
              file=sys.stderr)
        raise SystemExit(1) from None
    r = study.result
    if not r.converged:
        print(f"gsp-drake: calibrate: Levenberg-Marquardt did not converge in {r.iterations} "
              "iterations; nothing written", file=sys.stderr)
        raise SystemExit(1)
    out = write_outputs(study, args.out, source=args.measurements,
                        nominal_source=args.geometry or "Table 1")
    found = r.identifiability
    print(f"calibrated {len(study.fit_index)} poses in {study.fit_seconds * 1e3:.1f} ms: "
          f"{found.rank}/42 identifiable, condition number {found.condition_number:.4g}, "
          f"O1 {found.observability_index:.4g}; RMS residual "
          f"{_rms(r.residuals_before) * 1e6:.4g} -> {_rms(r.residuals_after) * 1e6:.4g} µm")
    for direction in found.unidentifiable:
        print(f"  unidentifiable (kept at nominal): {direction.sentence}")
    v = study.validation
    if v["poses"]:
        print(f"held-out ({v['poses']} poses): FK position error RMS "
              f"{v['before']['position_rms_m'] * 1e6:.4g} -> "
              f"{v['after']['position_rms_m'] * 1e6:.4g} µm")
    print(f"wrote {out / 'calibrated.yaml'}, {out / 'report.md'}, {out / 'calibration.png'}")


def check_plan(args):
    """Every check of ``gsp-drake calibrate plan``, the candidate poses' draw included (a box
    the joint limits leave no pose of is refused here)."""
    geometry = load_geometry(args.geometry)
    if args.poses < MIN_FIT_POSES:
        raise ValueError(f"--poses must be at least {MIN_FIT_POSES} (7 parameters per leg "
                         f"and residuals to spare), got {args.poses}")
    if args.poses > MAX_PLAN_POSES or args.candidates > MAX_CANDIDATES:
        raise ValueError(f"--poses {args.poses} / --candidates {args.candidates}: at most "
                         f"{MAX_PLAN_POSES} poses of {MAX_CANDIDATES} candidates are planned")
    if args.candidates < args.poses:
        raise ValueError(f"--candidates ({args.candidates}) must be at least --poses "
                         f"({args.poses})")
    files.writable_folder(Path(args.out).parent, "--out's folder")
    start = time.perf_counter()
    try:
        candidates = calibration.candidate_poses(
            geometry, args.candidates, np.random.default_rng(args.seed),
            translation=args.translation, rotation_deg=args.rotation_deg)
    except ValueError as error:
        raise ValueError(f"--translation {args.translation:g} / --rotation-deg "
                         f"{args.rotation_deg:g}: {error}") from None
    return geometry, candidates, start, args


def run_plan(job) -> None:
    geometry, (positions, quaternions), start, args = job
    plan = calibration.choose_poses(geometry, args.poses, positions, quaternions)
    write_poses(args.out, plan.positions, plan.quaternions)
    print(f"planned {args.poses} poses of {plan.candidates} reachable candidates in "
          f"{time.perf_counter() - start:.2f} s: observability index O1 "
          f"{plan.observability_index:.4g}, condition number {plan.condition_number:.4g}")
    print(f"wrote {args.out}")


def check_simulate(args):
    truth = load_geometry(args.truth)
    times, positions, quaternions = read_poses(args.poses)
    noise = noise_model(truth, args.pose_std, args.orientation_std, args.reading_std)
    try:
        calibration.simulate_measurements(truth, positions, quaternions)  # stroke check
    except ValueError as error:
        raise ValueError(f"--poses {args.poses}: {error}") from None
    files.writable_folder(Path(args.out).parent, "--out's folder")
    return truth, times, positions, quaternions, noise, args


def run_simulate(job) -> None:
    truth, times, positions, quaternions, noise, args = job
    measured = calibration.simulate_measurements(
        truth, positions, quaternions, noise=noise, rng=np.random.default_rng(args.seed),
        times=times)
    write_measurements(args.out, measured)
    errors = "no noise" if noise is None else (
        f"noise: position {noise.position_std:g} m, orientation {noise.orientation_std:.3g} "
        f"rad per axis, readings {noise.reading_std:g} m (seed {args.seed})")
    print(f"wrote {args.out}: {len(measured)} poses of the platform {args.truth}, {errors}")


@contextlib.contextmanager
def _own_refusals():
    """Without the CLI's refusals: a ValueError is one line and exit status 2, as the CLI's."""
    try:
        yield
    except ValueError as error:
        print(f"gsp-drake: error: {shorten(str(error), 1000)}", file=sys.stderr)
        raise SystemExit(2) from None


def _handler(check, run, refusals):
    def handle(args):
        with refusals():
            job = check(args)
        run(job)
    return handle


class _CommandOrFile(argparse._SubParsersAction):
    """Sub-commands whose first word may instead be the measurement file: a first word that
    names no sub-command goes, with the rest, to the ``fit`` sub-command. (A file named like
    a sub-command: ``gsp-drake calibrate fit plan ...`` or ``./plan``.)"""

    class _AnyWord(collections.abc.Mapping):
        """The sub-commands as argparse's choices, letting its choice check pass any word."""

        def __init__(self, names):
            self._names = names

        def __getitem__(self, name):
            return self._names[name]

        def __iter__(self):
            return iter(self._names)

        def __len__(self):
            return len(self._names)

        def __contains__(self, name):
            return isinstance(name, str)

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.choices = self._AnyWord(self._name_parser_map)

    def __call__(self, parser, namespace, values, option_string=None):
        if values and values[0] not in self._name_parser_map:
            values = [FIT_COMMAND, *values]
        super().__call__(parser, namespace, values, option_string)


def _seed(text):
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a non-negative integer, got {text}") \
            from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be a non-negative integer, got {text}")
    return value


def _fraction(text):
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number in [0, 1), got {text}") from None
    if not 0 <= value < 1:
        raise argparse.ArgumentTypeError(f"must be a number in [0, 1), got {text}")
    return value


def _noise_options(parser, positive_float):
    parser.add_argument("--pose-std", type=positive_float, default=None, metavar="M",
                        help="the instrument's position error, m per axis")
    parser.add_argument("--orientation-std", type=positive_float, default=None,
                        metavar="RAD", help="its orientation error, rad per axis (default: "
                        "--pose-std / the platform joints' RMS radius)")
    parser.add_argument("--reading-std", type=positive_float, default=None, metavar="M",
                        help="each leg reading's error, m")


def add_calibrate_parser(subparsers, positive_float, positive_int, *,
                         refusals=None) -> argparse.ArgumentParser:
    """Adds ``calibrate`` to the CLI's sub-commands: ``calibrate MEASUREMENTS.csv --out DIR``
    (also ``calibrate fit ...``), ``calibrate plan`` and ``calibrate simulate``. Each sets
    ``run`` to a handler that checks everything inside ``refusals()`` (the CLI's: a ValueError
    there is a one-line refusal, exit 2; default an equivalent of its own) and then runs."""
    refusals = refusals or _own_refusals
    calibrate = subparsers.add_parser(
        "calibrate", help="kinematic calibration from measured poses and leg readings",
        description="gsp-drake calibrate MEASUREMENTS.csv --out DIR [options] | calibrate "
        "plan --poses N --out poses.csv | calibrate simulate --truth TRUE.yaml --poses "
        "poses.csv --out MEAS.csv")
    commands = calibrate.add_subparsers(dest="calibrate_command", required=True,
                                        action=_CommandOrFile,
                                        metavar="MEASUREMENTS.csv | plan | simulate")
    fit = commands.add_parser(FIT_COMMAND, prog=calibrate.prog,
                              help="identify the geometry from a measurement file "
                              "(the default: 'calibrate MEASUREMENTS.csv ...')")
    fit.add_argument("measurements", metavar="MEASUREMENTS.csv",
                     help="header t,x,y,z,qw,qx,qy,qz,r1,...,r6 (pose of P in B, SI)")
    fit.add_argument("--out", required=True, metavar="DIR")
    fit.add_argument("--geometry", default=None, metavar="NOMINAL.yaml",
                     help="the nominal geometry (default: Table 1)")
    _noise_options(fit, positive_float)
    fit.add_argument("--holdout", type=_fraction, default=DEFAULT_HOLDOUT, metavar="SHARE",
                     help="share of the poses held out to validate (default 0.2)")
    fit.add_argument("--seed", type=_seed, default=0, help="of the held-out draw")
    fit.add_argument("--tolerance", type=positive_float,
                     default=calibration.RELATIVE_SINGULAR_TOLERANCE,
                     help="relative singular value below which a direction is unidentifiable")
    fit.set_defaults(run=_handler(check_calibrate, run_calibrate, refusals))
    plan = commands.add_parser("plan", help="plan N reachable poses of maximal "
                               "observability")
    plan.add_argument("--poses", type=positive_int, required=True, metavar="N")
    plan.add_argument("--out", required=True, metavar="poses.csv")
    plan.add_argument("--geometry", default=None, metavar="FILE",
                      help="the nominal geometry (default: Table 1)")
    plan.add_argument("--seed", type=_seed, default=0, help="of the candidate poses")
    plan.add_argument("--candidates", type=positive_int, default=calibration.PLAN_CANDIDATES,
                      help="reachable candidate poses to choose from")
    plan.add_argument("--translation", type=positive_float,
                      default=calibration.PLAN_TRANSLATION, metavar="M",
                      help="candidates within ± this of home on each axis")
    plan.add_argument("--rotation-deg", type=positive_float,
                      default=calibration.PLAN_ROTATION_DEG, metavar="DEG",
                      help="candidates' roll, pitch and yaw within ± this")
    plan.set_defaults(run=_handler(check_plan, run_plan, refusals))
    simulate = commands.add_parser("simulate", help="a measurement file of a known platform")
    simulate.add_argument("--truth", required=True, metavar="TRUE.yaml")
    simulate.add_argument("--poses", required=True, metavar="poses.csv")
    simulate.add_argument("--out", required=True, metavar="MEAS.csv")
    _noise_options(simulate, positive_float)
    simulate.add_argument("--seed", type=_seed, default=0, help="of the noise")
    simulate.set_defaults(run=_handler(check_simulate, run_simulate, refusals))
    return calibrate
