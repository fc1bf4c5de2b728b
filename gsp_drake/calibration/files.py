"""A calibration's files: a measurement CSV has the header ``t,x,y,z,qw,qx,qy,qz,r1,...,r6``
(any column order; the platform pose p_BoPo_B in m and R_BP's quaternion, w first, as the
instrument measured them; the six leg readings in m); a poses CSV (``calibrate plan``'s output,
``calibrate simulate``'s input) the first eight of them."""

import csv
import io
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike

from gsp_drake import files
from gsp_drake.calibration import model as calibration
from gsp_drake.errors import shorten
from gsp_drake.geometry import GspGeometry
from gsp_drake.kinematics.poses import QUATERNION_NORM_TOLERANCE

POSE_COLUMNS = ("t", "x", "y", "z", "qw", "qx", "qy", "qz")
READING_COLUMNS = tuple(f"r{i}" for i in range(1, 7))
MEASUREMENT_COLUMNS = POSE_COLUMNS + READING_COLUMNS
MAX_CSV_BYTES = 100 * 1024 ** 2
MAX_POSES = 20_000  # in a measurement or poses file: a 120 000 x 42 Jacobian, 40 MB


def _read_csv(path: str | Path, what: str, required: Sequence[str],
              allowed: Sequence[str]) -> dict[str, np.ndarray]:
    """The rows of a CSV whose header holds every ``required`` column and only ``allowed``
    ones, as a dict of float arrays; ValueError naming the file, row and column of anything
    else (a missing column, a non-number, NaN or inf, a ragged row)."""
    path = Path(path)
    # A UTF-8 byte-order mark (Excel's "CSV UTF-8") is no part of the first column's name.
    text = files.read_input_text(path, what, MAX_CSV_BYTES).removeprefix("\ufeff")
    reader = csv.reader(io.StringIO(text))
    try:
        header = [name.strip() for name in next(reader)]
    except StopIteration:
        raise ValueError(f"{what} {path} is empty: it needs the header "
                         f"{','.join(required)}") from None
    except csv.Error as error:
        raise ValueError(f"{what} {path}: malformed CSV ({error})") from None
    _check_separator(header, path, what)
    problem = files.csv_header_problem(header, required=required, allowed=allowed)
    if problem is not None:
        name = problem.names[0]
        raise ValueError(f"{what} {path}: " + {
            "duplicated": f"column {name!r} appears more than once",
            "missing": f"missing column {name!r} (the header must hold {','.join(required)})",
            "unknown": f"unknown column {shorten(name, 40)!r} (the header holds "
                       f"{','.join(required)})"}[problem.kind])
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


def _check_separator(header: list[str], path: Path, what: str) -> None:
    """Refuses a header that is one column holding ``;``, tab or ``|`` separated names (a
    spreadsheet's export with another separator, often with comma decimals)."""
    if len(header) != 1:
        return
    for separator, name in ((";", "';'"), ("\t", "tabs"), ("|", "'|'")):
        if separator in header[0]:
            raise ValueError(
                f"{what} {path}: the header is one column, {shorten(header[0], 40)!r}, "
                f"separated by {name}: the file must be comma-separated, with decimal points "
                "(a spreadsheet: export as CSV with ',' between values and '.' in numbers)")


def _unit_quaternions(columns: dict[str, np.ndarray], what: str,
                      path: str | Path) -> np.ndarray:
    """The quaternion columns (K, 4), normalised; ValueError naming the line of one whose
    norm is not 1 within ``QUATERNION_NORM_TOLERANCE``."""
    q = np.column_stack([columns[name] for name in ("qw", "qx", "qy", "qz")])
    norm = np.linalg.norm(q, axis=1)
    bad = np.flatnonzero(np.abs(norm - 1.0) > QUATERNION_NORM_TOLERANCE)
    if bad.size:
        k = bad[0]
        raise ValueError(f"{what} {path}, line {k + 2}: the quaternion (qw, qx, qy, qz) has "
                         f"norm {norm[k]:.9g}, not 1 within {QUATERNION_NORM_TOLERANCE:g}")
    return q / norm[:, None]


def read_measurements(path: str | Path) -> calibration.Measurements:
    """A measurement CSV (``MEASUREMENT_COLUMNS``); ValueError naming what is wrong."""
    what = "measurement file"
    columns = _read_csv(path, what, MEASUREMENT_COLUMNS, MEASUREMENT_COLUMNS)
    return calibration.Measurements(
        positions=np.column_stack([columns[n] for n in "xyz"]),
        quaternions=_unit_quaternions(columns, what, path),
        readings=np.column_stack([columns[n] for n in READING_COLUMNS]),
        times=columns["t"])


def read_poses(path: str | Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(times, positions, quaternions) of a poses CSV (``POSE_COLUMNS``; reading columns, as
    in a measurement file, are allowed and ignored)."""
    what = "poses file"
    columns = _read_csv(path, what, POSE_COLUMNS, MEASUREMENT_COLUMNS)
    return (columns["t"], np.column_stack([columns[n] for n in "xyz"]),
            _unit_quaternions(columns, what, path))


def _csv_text(header: Sequence[str], rows: np.ndarray) -> str:
    """The CSV text of ``rows`` under ``header``, each value as repr (round-trips exactly)."""
    lines = [",".join(header)]
    lines += [",".join(repr(float(v)) for v in row) for row in rows]
    return "\n".join(lines) + "\n"


def write_poses(path: str | Path, positions: np.ndarray, quaternions: np.ndarray,
                times: ArrayLike | None = None) -> None:
    """A poses CSV (``POSE_COLUMNS``; times default 0, 1, 2, ...)."""
    times = np.arange(len(positions), dtype=float) if times is None else times
    files.write_text(path, _csv_text(POSE_COLUMNS, np.column_stack([times, positions,
                                                                     quaternions])))


def write_measurements(path: str | Path, measurements: calibration.Measurements) -> None:
    """A measurement CSV (``MEASUREMENT_COLUMNS``)."""
    files.write_text(path, _csv_text(MEASUREMENT_COLUMNS, np.column_stack([
        measurements.times, measurements.positions, measurements.quaternions,
        measurements.readings])))


def load_geometry(path: str | Path | None) -> GspGeometry:
    """The geometry YAML ``path`` (None: Table 1)."""
    return GspGeometry.from_yaml(path) if path else GspGeometry.default()


