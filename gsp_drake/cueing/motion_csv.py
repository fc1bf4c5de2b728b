"""A vehicle's motion for the cueing filter, as CSV: read, checked, resampled to the loop's
step; the shipped manoeuvres.

The file has the header ``t,fx,fy,fz,wx,wy,wz`` (any order; other columns are ignored): time
(s), the specific force at the driver's head (m/s²; a vehicle at rest reads fz = +9.81) and
the angular velocity (rad/s), in the head frame (x forward, y left, z up), at any sample rate
of at least 10 Hz. A file that does not fit is refused by name (``ValueError``): a missing
column, a value that is not a finite number, time that does not increase, a rate below 10 Hz.
"""

import csv
import dataclasses
import io
import math
from collections.abc import Sequence
from importlib.resources import as_file, files
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike

from gsp_drake import files as gsp_files
from gsp_drake.cueing.names import MANOEUVRES
from gsp_drake.errors import shorten

COLUMNS = ("t", "fx", "fy", "fz", "wx", "wy", "wz")
MIN_RATE_HZ = 10.0
MAX_CSV_BYTES = 512 * 1024 ** 2  # an hour at 1 kHz is ~250 MB
# A specific force that averages below this along the head's z axis is not a vehicle's
# specific force (gravity included): most likely accelerations without gravity.
MIN_MEAN_FZ = 2.5  # m/s², about g/4


@dataclasses.dataclass(frozen=True)
class VehicleMotion:
    """Samples of a vehicle's motion at the head: ``time`` (N,), s, strictly increasing;
    ``specific_force`` (N, 3), m/s²; ``angular_velocity`` (N, 3), rad/s; head frame."""

    time: np.ndarray
    specific_force: np.ndarray
    angular_velocity: np.ndarray

    @property
    def samples(self) -> np.ndarray:
        """(N, 6): fx, fy, fz, wx, wy, wz, the cueing filter's ``vehicle_motion``."""
        return np.hstack([self.specific_force, self.angular_velocity])

    @property
    def duration(self) -> float:
        """The last sample's time after the first (s)."""
        return float(self.time[-1] - self.time[0])

    @classmethod
    def from_samples(cls, time: ArrayLike, samples: ArrayLike, *, what: str = "motion"
                     ) -> "VehicleMotion":
        """From time (N,) and samples (N, 6), checked as a file is."""
        time = np.asarray(time, dtype=float)
        samples = np.asarray(samples, dtype=float)
        if time.ndim != 1 or samples.shape != (len(time), 6):
            raise ValueError(f"{what}: time (N,) and samples (N, 6) expected, got "
                             f"{time.shape} and {samples.shape}")
        table = np.column_stack([time, samples])
        _check_table(table, what, lines=np.arange(len(time)) + 1, line_word="sample")
        return cls(time=time.copy(), specific_force=samples[:, :3].copy(),
                   angular_velocity=samples[:, 3:].copy())


def _check_table(table: np.ndarray, what: str, *, lines: Sequence[int] | np.ndarray,
                 line_word: str) -> None:
    """The checks every motion passes: finite values, ≥ 2 samples, increasing time, ≥ 10
    Hz, gravity in fz. ``lines`` numbers the rows for the messages."""
    if len(table) < 2:
        raise ValueError(f"{what}: {len(table)} sample(s); a motion needs at least 2")
    bad = ~np.isfinite(table)
    if bad.any():
        row, column = np.argwhere(bad)[0]
        raise ValueError(f"{what}: column {COLUMNS[column]} at {line_word} {lines[row]} is "
                         f"{float(table[row, column])}: values must be finite numbers")
    time = table[:, 0]
    steps = np.diff(time)
    if np.any(steps <= 0):
        k = int(np.argmax(steps <= 0))
        raise ValueError(f"{what}: column t does not increase at {line_word} {lines[k + 1]} "
                         f"(t = {float(time[k + 1]):.9g} s after t = {float(time[k]):.9g} s): time "
                         "must be strictly increasing")
    widest = int(np.argmax(steps))
    if steps[widest] > (1.0 + 1e-9) / MIN_RATE_HZ:
        raise ValueError(
            f"{what}: the sample rate is below {MIN_RATE_HZ:g} Hz: column t jumps by "
            f"{steps[widest]:.6g} s ({1.0 / steps[widest]:.3g} Hz) between {line_word}s "
            f"{lines[widest]} and {lines[widest + 1]} (t = {float(time[widest]):.9g} to "
            f"{float(time[widest + 1]):.9g} s)")
    mean_fz = float(np.mean(table[:, 3]))
    if mean_fz < MIN_MEAN_FZ:
        raise ValueError(
            f"{what}: column fz averages {mean_fz:.4g} m/s²: the specific force must include "
            "gravity (a vehicle at rest reads fz = +9.81 m/s², z up); were accelerations given "
            "instead?")


def read_motion_csv(path: str | Path) -> VehicleMotion:
    """Reads and checks a motion CSV; ``ValueError`` naming the file, the column, the line
    and the value for anything it refuses. A motion longer than a run may be (the memory
    its loop would take at the loop's default step) is refused from the file's first and
    last lines, before the rest is read (an hour at 1 kHz took 24 s and 3 GB to parse)."""
    path = Path(path)
    span = _peek_time_span(path)
    if span is not None:
        _check_span(span, f"motion file {path}")
    text = gsp_files.read_input_text(path, "motion file", MAX_CSV_BYTES)
    return parse_motion_csv(text, what=f"motion file {path}")


PEEK_BYTES = 64 * 1024  # read at each end of a motion file to find its first and last t


def _peek_time_span(path: Path) -> tuple[float, float] | None:
    """The t of a motion file's first data line and of its last line, read from its two ends
    (``PEEK_BYTES`` each); None if they do not read plainly as a header with ``t`` and two
    rows of its length (the full parse then says what is wrong)."""
    try:
        with path.open("rb") as handle:
            head = handle.read(PEEK_BYTES)
            size = handle.seek(0, 2)
            handle.seek(max(0, size - PEEK_BYTES))
            tail = handle.read()
    except OSError:
        return None  # read_input_text words it
    head_lines = [line for line in head.decode("utf-8", "replace").splitlines() if line.strip()]
    tail_lines = [line for line in tail.decode("utf-8", "replace").splitlines() if line.strip()]
    if len(head_lines) < 3 or not tail_lines:  # the header, a whole first row
        return None
    header, first, last = csv.reader([head_lines[0], head_lines[1], tail_lines[-1]])
    header = [cell.strip() for cell in header]
    if "t" not in header or len(first) != len(header) or len(last) != len(header):
        return None
    column = header.index("t")
    try:
        span = float(first[column]), float(last[column])
    except ValueError:
        return None
    return span if all(math.isfinite(t) for t in span) and span[1] > span[0] else None


def _check_span(span: tuple[float, float], what: str) -> None:
    """ValueError if the motion from t = ``span[0]`` to ``span[1]`` (s), on the loop's grid
    (as ``resample`` makes it), is longer than a run may be."""
    from gsp_drake.simulation.scenarios import ScenarioConfig, check_run_memory

    time_step = ScenarioConfig().time_step
    steps = int(math.floor((span[1] - span[0]) / time_step * (1.0 + 1e-12)))
    try:
        check_run_memory(steps * time_step, time_step)
    except ValueError as error:
        raise ValueError(f"{what}: its first and last lines run from t = {span[0]:.9g} s to "
                         f"{span[1]:.9g} s: {error}; cut the motion into shorter files") \
            from None


def parse_motion_csv(text: str, *, what: str = "motion CSV") -> VehicleMotion:
    """A motion from the text of a CSV file (see ``read_motion_csv``)."""
    reader = csv.reader(io.StringIO(text))
    header: list[str] | None = None
    header_line = 0
    rows: list[list[str]] = []
    lines: list[int] = []
    for row in reader:
        if not any(cell.strip() for cell in row):
            continue  # blank lines
        if header is None:
            header, header_line = [cell.strip() for cell in row], reader.line_num
            continue
        rows.append(row)
        lines.append(reader.line_num)
    if header is None:
        raise ValueError(f"{what}: empty; expected the header {','.join(COLUMNS)}")
    problem = gsp_files.csv_header_problem(header, required=COLUMNS)
    if problem is not None and problem.kind == "duplicated":
        raise ValueError(f"{what}: column {problem.names[0]} appears more than once in the "
                         f"header (line {header_line})")
    if problem is not None:  # missing columns
        raise ValueError(f"{what}: missing column {', '.join(problem.names)} (the header at "
                         f"line {header_line} is {shorten(','.join(header))}; expected "
                         f"{','.join(COLUMNS)})")
    index = [header.index(name) for name in COLUMNS]
    table = np.empty((len(rows), len(COLUMNS)))
    for k, (row, line) in enumerate(zip(rows, lines)):
        if len(row) != len(header):
            raise ValueError(f"{what}: line {line} has {len(row)} fields, the header "
                             f"{len(header)}")
        for j, i in enumerate(index):
            cell = row[i].strip()
            value: float | None
            try:
                value = float(cell)
            except ValueError:
                value = None
            if value is None or not math.isfinite(value):
                raise ValueError(f"{what}: column {COLUMNS[j]} at line {line} is "
                                 f"{shorten(repr(cell))}: "
                                 f"{'not a number' if value is None else 'not finite'}")
            table[k, j] = value
    _check_table(table, what, lines=lines, line_word="line")
    return VehicleMotion(time=table[:, 0].copy(), specific_force=table[:, 1:4].copy(),
                         angular_velocity=table[:, 4:7].copy())


def motion_csv_text(motion: VehicleMotion, *, digits: int = 6) -> str:
    """The CSV text of a motion (the header ``t,fx,fy,fz,wx,wy,wz``)."""
    # Rounded first, then + 0.0: no "-0.000000" for a value that rounds to zero.
    table = np.round(np.column_stack([motion.time, motion.samples]), digits) + 0.0
    body = "\n".join(",".join(f"{value:.{digits}f}" for value in row) for row in table)
    return ",".join(COLUMNS) + "\n" + body + "\n"


def write_motion_csv(path: str | Path, motion: VehicleMotion, *, digits: int = 6) -> Path:
    """Writes a motion as CSV (atomically: the file appears whole or not at all)."""
    path = Path(path)
    gsp_files.write_text(path, motion_csv_text(motion, digits=digits))
    return path


def resample(motion: VehicleMotion, time_step: float) -> VehicleMotion:
    """The motion on the loop's grid t_k = k ``time_step`` from its first sample (time starts
    at 0), by linear interpolation, up to the last grid point within the motion. Above the
    source rate this interpolates; below it, samples between grid points are skipped (the
    cueing filter's low-passed channels do not need them)."""
    try:
        time_step = float(time_step)
    except (TypeError, ValueError):
        raise ValueError(f"time_step must be a number, got {shorten(time_step)}") from None
    if not (math.isfinite(time_step) and 0 < time_step <= 1.0 / MIN_RATE_HZ):
        raise ValueError(f"time_step = {shorten(time_step)}: must be in (0, "
                         f"{1.0 / MIN_RATE_HZ:g}] s")
    source_time = motion.time - motion.time[0]
    steps = int(math.floor(source_time[-1] / time_step * (1.0 + 1e-12)))
    grid = np.arange(steps + 1) * time_step
    samples = motion.samples
    resampled = np.column_stack([np.interp(grid, source_time, samples[:, j])
                                 for j in range(6)])
    return VehicleMotion(time=grid, specific_force=resampled[:, :3],
                         angular_velocity=resampled[:, 3:])


def manoeuvre_dir() -> Path:
    """The folder of the shipped manoeuvres (``scripts/make_manoeuvres.py`` writes them)."""
    with as_file(files("gsp_drake.cueing").joinpath("manoeuvres")) as path:
        return Path(path)


def manoeuvre_path(name: str) -> Path:
    """The CSV of a shipped manoeuvre; ValueError for another name."""
    if name not in MANOEUVRES:
        raise ValueError(f"manoeuvre {shorten(name)} is not shipped; choose from "
                         f"{', '.join(MANOEUVRES)}")
    return manoeuvre_dir() / f"{name}.csv"


def load_manoeuvre(name: str) -> VehicleMotion:
    """A shipped manoeuvre (``MANOEUVRES``), read and checked as any file."""
    return read_motion_csv(manoeuvre_path(name))
