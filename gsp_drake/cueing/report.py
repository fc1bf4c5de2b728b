"""The cue run (``cue``, what ``gsp-drake cue MOTION.csv --out DIR`` calls): a vehicle's motion
through the motion-cueing filter and the real closed loop, and what the driver would perceive
of it.

    vehicle motion (CSV, resampled to the loop's 1 ms) --> cueing filter (Drake Simulator)
    --> commanded platform pose --> IK: r_g, ṙ_g, r̈_g (DesiredSamples.from_poses)
    --> controller stack --> station (build_closed_loop(..., desired=))
    --> the station's true pose --> vestibular model, beside the vehicle's

The run is the default scenario's (``ScenarioConfig()``: Table 1, 1 ms, ideal drives, no
disturbance, no faults) with the motion's duration, and its mass mismatch left on: the
simulated platform is ``uncertainty.mass_scale`` = 1.2 × the controllers' nominal model, as in
the paper's Cases 1-3, so the actual motion is that of a controller meeting the uncertainty
it was designed for. The default controller is the paper's proposed one.

Outputs: ``cue.json`` (status, perceived errors per head axis of the actual platform's motion
and, for comparison, of the commanded one, the pose tracking, and ``gsp_drake.metrics.run_metrics``'
limit events, margins and tracking metrics), ``cue.npz`` (the poses, motions and perceived
signals, with the run's own signals), ``cue_<axis>.png`` for surge, sway, heave, roll, pitch
and yaw (``figures.write_cue_figures``) and, with ``html``, ``replay.html`` with the
commanded pose as the ghost.
"""

import dataclasses
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike

from gsp_drake import files
from gsp_drake.control.base import LegController
from gsp_drake.control.registry import make_controller
from gsp_drake.cueing import figures as plots
from gsp_drake.cueing.motion_csv import (
    MANOEUVRES,
    VehicleMotion,
    load_manoeuvre,
    read_motion_csv,
    resample,
)
from gsp_drake.cueing.names import DEFAULT_CONTROLLER
from gsp_drake.cueing.vestibular import perceived, perception_errors, platform_motion
from gsp_drake.cueing.washout import CueingParameters, CueingRun, simulate_cueing
from gsp_drake.errors import RunFailedError, refusing, shorten
from gsp_drake.metrics import run_metrics
from gsp_drake.simulation import replay
from gsp_drake.simulation.closed_loop import ClosedLoop, Run, build_closed_loop, simulate
from gsp_drake.simulation.scenarios import ScenarioConfig
from gsp_drake.stack.desired_trajectory import DesiredSamples

PARAMETER_FIELDS = tuple(field.name for field in dataclasses.fields(CueingParameters))
MAX_LAG_S = 5.0  # the perceived lag is searched within ± this


def read_cueing_parameters(path: str | Path) -> CueingParameters:
    """``CueingParameters`` with the fields of a YAML mapping written over the defaults (read
    through ``files.read_yaml``: aliases refused, size bounded); ValueError naming the file and
    the field for an unknown field or a bad value (a number, or 3 for a per-axis field)."""
    data, _ = files.read_yaml(path, "cueing parameters file")
    where = f"cueing parameters file {path}"
    if data is None:
        return CueingParameters()
    if not isinstance(data, dict):
        raise ValueError(f"{where}: must be a mapping of CueingParameters fields, got "
                         f"{shorten(data)}")
    unknown = sorted(str(key) for key in data if key not in PARAMETER_FIELDS)
    if unknown:
        raise ValueError(f"{where}: unknown field {unknown[0]} (the fields: "
                         f"{', '.join(PARAMETER_FIELDS)})")
    for key, value in data.items():
        items = value if isinstance(value, list) else [value]
        if any(isinstance(item, bool) or not isinstance(item, (int, float)) for item in items):
            raise ValueError(f"{where}: {key} = {shorten(value)}: must be a number or a list "
                             "of 3 numbers (x, y, z)")
    try:
        return CueingParameters(**data)
    except ValueError as error:
        raise ValueError(f"{where}: {error}") from None


def resolve_motion(text: str) -> tuple[VehicleMotion, str]:
    """(the motion, its name) of a CSV path or a shipped manoeuvre's name (a file of that
    name, if there is one, is read instead)."""
    path = Path(text)
    if text in MANOEUVRES and not path.exists():
        return load_manoeuvre(text), text
    if not path.exists() and not path.suffix:
        raise ValueError(f"motion {shorten(text)}: no such file, nor a shipped manoeuvre "
                         f"({', '.join(MANOEUVRES)})")
    return read_motion_csv(path), path.stem


def cue_scenario(grid: VehicleMotion, name: str) -> ScenarioConfig:
    """The scenario of a cue run: the defaults (Table 1, 1 ms, ideal drives, mass mismatch
    1.2) for the resampled motion's duration (checked as any scenario: a motion too long for
    the memory a run may take is refused by name)."""
    return ScenarioConfig(name=f"cue_{name}", description=f"motion cueing of {name}",
                          duration=float(grid.time[-1])).validate()


@dataclasses.dataclass
class CuePlan:
    """A cue run, ready to simulate: the motion on the loop's grid, the filter's run (two
    steps beyond: the loop's desired samples and their differences need them), the loop
    built with its poses."""

    name: str
    motion: VehicleMotion
    parameters: CueingParameters
    controller_name: str
    cue: CueingRun
    loop: ClosedLoop


def plan_cue(motion: VehicleMotion, *, name: str, parameters: CueingParameters | None = None,
             controller: str | LegController = DEFAULT_CONTROLLER) -> CuePlan:
    """The filter's run on ``motion`` (any rate: resampled to the loop's step) and the closed
    loop that tracks its poses; ValueError for a motion too short or too long, or a cue that
    leaves the stroke (the message says how to scale it down)."""
    parameters = parameters if parameters is not None else CueingParameters()
    time_step = ScenarioConfig().time_step
    grid = resample(motion, time_step)
    if len(grid.time) < 2:
        raise ValueError(f"motion {name}: {motion.duration:g} s is shorter than one step of "
                         f"the loop ({time_step:g} s)")
    scenario = cue_scenario(grid, name)
    geometry = scenario.load_geometry()
    # Two steps beyond the motion's end (its last sample held): the loop's desired samples
    # go one step past the end, and their central differences one more.
    samples = np.vstack([grid.samples, grid.samples[-1:], grid.samples[-1:]])
    cue = simulate_cueing(np.arange(len(samples)) * time_step, samples, parameters,
                          time_step=time_step, home_position=geometry.home_position)
    desired = DesiredSamples.from_poses(geometry, cue.pose, time_step)
    if isinstance(controller, str):
        controller_name, controller = controller, make_controller(controller)
    else:
        controller_name = type(controller).__name__
    try:
        loop = build_closed_loop(scenario, controller, desired=desired)
    except ValueError as error:
        if "leave the stroke" not in str(error):
            raise
        raise ValueError(f"motion {name}: the cue leaves the platform's stroke: {error}; scale "
                         "the translational channel down (translational_scale and "
                         "translational_limit in `cueing`; cueing_workspace.workspace_scale "
                         "finds the largest factor that fits), or limit the tilt "
                         "(tilt_limit_deg)") from None
    return CuePlan(name=name, motion=grid, parameters=parameters,
                   controller_name=controller_name, cue=cue, loop=loop)


def quaternion_rpy(quaternion: ArrayLike) -> np.ndarray:
    """(roll, pitch, yaw) (N, 3) of unit quaternions w-x-y-z, R = Rz(yaw) Ry(pitch) Rx(roll)
    (the cueing filter's convention)."""
    w, x, y, z = np.asarray(quaternion, dtype=float).T
    return np.column_stack([
        np.arctan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y)),
        np.arcsin(np.clip(2.0 * (w * y - z * x), -1.0, 1.0)),
        np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))])


def _continuous_unit(quaternion: ArrayLike) -> np.ndarray:
    """Unit quaternions with no sign flip from one sample to the next (q and −q are the same
    rotation; the rate 2 q* ⊗ q̇ needs them continuous)."""
    q = np.asarray(quaternion, dtype=float)
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    flips = np.concatenate([[False], np.einsum("ij,ij->i", q[1:], q[:-1]) < 0])
    return np.where((np.cumsum(flips) % 2 == 1)[:, None], -q, q)


def _from_rest(motion: VehicleMotion, quaternion: np.ndarray, gravity: float) -> VehicleMotion:
    """The platform's motion with its first sample that of rest (f = R_0ᵀ g e_z, ω = 0): the
    plant and the filter start at rest at t_0, where ``platform_motion``'s one-sided end
    estimate would copy the next step's acceleration, and the vestibular model starts from
    the steady state of the first sample (the loop's first step jolts the platform at ±50
    m/s², which held as a steady state would be felt for the otoliths' 5 s)."""
    force = motion.specific_force.copy()
    rate = motion.angular_velocity.copy()
    w, x, y, z = quaternion[0]
    force[0] = gravity * np.array([2.0 * (x * z - w * y), 2.0 * (y * z + w * x),
                                   1.0 - 2.0 * (x * x + y * y)])  # R_0ᵀ e_z
    rate[0] = 0.0
    return VehicleMotion(time=motion.time, specific_force=force, angular_velocity=rate)


def _excursion(position: np.ndarray, rpy: np.ndarray, home: np.ndarray) -> dict[str, list]:
    offset = position - home
    return {"peak_excursion_m": np.max(np.abs(offset), axis=0).tolist(),
            "peak_attitude_deg": np.degrees(np.max(np.abs(rpy), axis=0)).tolist(),
            "final_offset_m": offset[-1].tolist()}


def _signal_rms(values: np.ndarray) -> dict[str, float]:
    """RMS per axis of a perceived signal's departure from its first (steady) value."""
    departure = values - values[:1]
    return dict(zip("xyz", np.sqrt(np.mean(departure ** 2, axis=0)).tolist()))


@dataclasses.dataclass
class CueResult:
    """A finished cue run: ``metrics`` (cue.json), ``arrays`` (cue.npz), the ``run`` and the
    files ``cue`` wrote."""

    metrics: dict
    arrays: dict
    run: Run
    written: list[Path] = dataclasses.field(default_factory=list)


def run_cue(plan: CuePlan) -> CueResult:
    """Simulates the plan's loop and compares what the driver would perceive: the vehicle's
    motion and the platform's actual motion (the station's true pose; the head at the
    platform's origin, where the filter renders the motion) through the same vestibular
    model. A diverged run comes back with its status and no perception (its signals stop
    early)."""
    run = simulate(plan.loop)
    metrics, signals = run_metrics(run)
    loop = plan.loop
    header = {"motion": plan.name, "controller": plan.controller_name,
              "duration_s": float(plan.motion.time[-1]),
              "time_step_s": loop.scenario.time_step,
              "mass_scale": loop.scenario.uncertainty.mass_scale,
              "drives": loop.scenario.drives.kind,
              "cueing_parameters": dataclasses.asdict(plan.parameters)}
    if metrics["status"] != "ok":
        return CueResult(metrics={**metrics, **header}, arrays=signals, run=run)
    time = signals["time"]
    n = len(time)
    g = plan.parameters.gravity
    commanded = plan.cue.pose[:n]
    actual_q = _continuous_unit(signals["true_quaternion"])
    actual = np.hstack([signals["true_position"], actual_q])
    vehicle = plan.motion
    commanded_motion = _from_rest(platform_motion(time, commanded[:, :3], commanded[:, 3:],
                                                  gravity=g), commanded[:, 3:], g)
    actual_motion = _from_rest(platform_motion(time, actual[:, :3], actual_q, gravity=g),
                               actual_q, g)
    arrays = {"vehicle_motion": vehicle.samples, "commanded_pose": commanded,
              "platform_pose": actual, "commanded_pose_rpy": plan.cue.pose_rpy[:n],
              "platform_pose_rpy": np.hstack([actual[:, :3], quaternion_rpy(actual_q)])}
    for key, motion in (("vehicle", vehicle), ("commanded", commanded_motion),
                        ("platform", actual_motion)):
        f, w = perceived(time, motion.specific_force, motion.angular_velocity)
        arrays[f"perceived_{key}_specific_force"] = f
        arrays[f"perceived_{key}_angular_velocity"] = w
        if key != "vehicle":
            arrays[f"{key}_specific_force"] = motion.specific_force
            arrays[f"{key}_angular_velocity"] = motion.angular_velocity
    position_error = np.linalg.norm(actual[:, :3] - commanded[:, :3], axis=1)
    dot = np.abs(np.einsum("ij,ij->i", actual_q, commanded[:, 3:]))
    attitude_error = np.degrees(2.0 * np.arccos(np.clip(dot, 0.0, 1.0)))
    home = loop.geometry.home_position
    cue = {
        "perceived": perception_errors(vehicle, actual_motion, max_lag=MAX_LAG_S),
        "perceived_commanded": perception_errors(vehicle, commanded_motion,
                                                 max_lag=MAX_LAG_S),
        "perceived_vehicle_rms": {
            "specific_force_m_s2": _signal_rms(arrays["perceived_vehicle_specific_force"]),
            "angular_velocity_rad_s": _signal_rms(
                arrays["perceived_vehicle_angular_velocity"])},
        "platform_commanded": _excursion(commanded[:, :3], arrays["commanded_pose_rpy"][:, 3:],
                                         home),
        "platform_actual": _excursion(actual[:, :3], arrays["platform_pose_rpy"][:, 3:], home),
        "pose_tracking": {
            "max_position_error_m": float(position_error.max()),
            "rms_position_error_m": float(np.sqrt(np.mean(position_error ** 2))),
            "max_attitude_error_deg": float(attitude_error.max()),
            "rms_attitude_error_deg": float(np.sqrt(np.mean(attitude_error ** 2)))},
    }
    return CueResult(metrics={"status": metrics["status"], **header, **cue,
                              **{k: v for k, v in metrics.items() if k != "status"}},
                     arrays={**signals, **arrays}, run=run)


def write_cue(result: CueResult, out: str | Path, *, html: bool = False) -> list[Path]:
    """cue.npz, the figures, optionally replay.html, and cue.json last (a metrics file always
    has its arrays beside it); returns the paths."""
    out = Path(out)
    files.save_npz(out / "cue.npz", **result.arrays)
    written = [out / "cue.npz"]
    if result.metrics["status"] == "ok":
        written += plots.write_cue_figures(
            result.arrays, out,
            title=f"{result.metrics['motion']}: {result.metrics['controller']}")
        if html:
            written.append(Path(replay.write_replay(result.run, out / "replay.html")))
    files.write_json(out / "cue.json", result.metrics)
    return [out / "cue.json", *written]


def summary_table(metrics: dict) -> str:
    """The perceived errors of the actual platform per head axis, as lines of text."""
    lines = [f"{'':<22}{'x':>22}{'y':>22}{'z':>22}",
             "perceived error: RMS / peak (lag s)"]
    for key, unit, label in (("perceived_specific_force", "m_s2", "specific force m/s²"),
                             ("perceived_angular_velocity", "rad_s", "ang. velocity rad/s")):
        cells = []
        for axis in "xyz":
            row = metrics["perceived"][key][axis]
            lag = "-" if row["lag_s"] is None else f"{row['lag_s']:.2f}"
            cells.append(f"{row[f'rms_error_{unit}']:.3f} / {row[f'peak_error_{unit}']:.3f} "
                         f"({lag})")
        lines.append(f"{label:<22}" + "".join(f"{c:>22}" for c in cells))
    margin = min(metrics["margins"]["min_stroke_margin_m"])
    events = sum(len(v) for v in metrics["events"].values())
    lines.append(f"platform: min stroke margin {1e3 * margin:.1f} mm, {events} limit event(s), "
                 f"pose tracking max {1e3 * metrics['pose_tracking']['max_position_error_m']:.2f}"
                 f" mm / {metrics['pose_tracking']['max_attitude_error_deg']:.3f}°")
    return "\n".join(lines)


def summary_text(result: CueResult) -> str:
    """A finished cue in a few lines: its status, ``summary_table`` and the files written
    (``gsp-drake cue`` prints it; cue.json holds everything)."""
    m = result.metrics
    return "\n".join([f"status {m['status']}: {m['motion']} ({m['duration_s']:g} s) with "
                      f"{m['controller']}", summary_table(m),
                      f"wrote {', '.join(str(p) for p in result.written)}"])


def _cueing_parameters(cueing: str | Path | CueingParameters | None) -> CueingParameters:
    if isinstance(cueing, CueingParameters):
        return cueing
    return read_cueing_parameters(cueing) if cueing else CueingParameters()


def cue(motion: str | Path | VehicleMotion, *, out: str | Path,
        controller: str = DEFAULT_CONTROLLER,
        cueing: str | Path | CueingParameters | None = None, html: bool = False,
        name: str | None = None) -> CueResult:
    """``gsp-drake cue``: a vehicle's ``motion`` (a CSV path, a shipped manoeuvre's name or a
    ``VehicleMotion``, then called ``name``) through the cueing filter (``cueing``: its
    parameters, or a YAML file of their fields over the defaults) and the closed loop with
    ``controller``, and what a driver would perceive of it; writes ``write_cue``'s files in
    ``out`` (with ``html``, replay.html too). Everything is checked before the filter runs
    (``InputError``: a cue past the stroke too); a run that diverged writes its status and
    signals and ends in ``RunFailedError``."""
    with refusing():
        if isinstance(motion, VehicleMotion):
            vehicle, label = motion, name or "motion"
        else:
            vehicle, label = resolve_motion(str(motion))
        parameters = _cueing_parameters(cueing)
        make_controller(controller)  # refused by name before the filter runs
        folder = files.writable_folder(out, "`out`")
        plan = plan_cue(vehicle, name=label, parameters=parameters, controller=controller)
    print(f"cueing {label} ({plan.motion.time[-1]:g} s) with {controller} ...", flush=True)
    result = run_cue(plan)
    result.written = write_cue(result, folder, html=html)
    if result.metrics["status"] != "ok":
        m = result.metrics
        raise RunFailedError(f"the run diverged at t = {m['diverged_at_s']:.4f} s "
                             f"({m['signal']}): {m['message']}; wrote {folder / 'cue.json'} "
                             "(status, no perception) and the signals up to then")
    return result


__all__ = ["DEFAULT_CONTROLLER", "CuePlan", "CueResult", "cue", "plan_cue", "quaternion_rpy",
           "read_cueing_parameters", "resolve_motion", "run_cue", "summary_table",
           "summary_text", "write_cue"]
