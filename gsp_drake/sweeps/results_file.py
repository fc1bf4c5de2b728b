"""A sweep's results folder, bound to the study that made it: ``DIR/sweep.yaml`` (the resolved
spec and its hash), one writer at a time (``fcntl.flock`` on ``DIR/.lock``), and
``DIR/results.csv`` of whole rows only (each row carries a checksum of its cells; a row cut by
a kill or a full disk is dropped on resume and the file rewritten without it)."""

import contextlib
import csv
import datetime
import fcntl
import hashlib
import io
import os
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any, TextIO

import yaml

from gsp_drake import files
from gsp_drake.errors import shorten

CHECKSUM = "checksum"


class StudyMismatchError(ValueError):
    """``DIR`` holds the results of another study."""


def row_checksum(cells: Sequence[str]) -> str:
    """The checksum of a row's cells (every column but the checksum's own)."""
    return hashlib.sha256("\x1f".join(cells).encode()).hexdigest()[:16]


def _line(header: Sequence[str], row: dict[str, Any]) -> str:
    cells = ["" if row.get(k) is None else str(row.get(k, "")) for k in header[:-1]]
    buffer = io.StringIO()
    csv.writer(buffer, lineterminator="\n").writerow([*cells, row_checksum(cells)])
    return buffer.getvalue()


def whole_rows(path: str | Path, header: list[str]
               ) -> tuple[dict[str, dict[str, str]], int]:
    """(rows by run id, number of lines dropped): the rows of ``path`` that parse with every
    column and whose checksum matches, the first of each run id. ValueError if the header is
    not ``header``."""
    rows: dict[str, dict[str, str]] = {}
    dropped = 0
    with open(path, newline="") as handle:
        reader = csv.reader(handle)
        first = next(reader, None)
        if first is None:
            return rows, 0
        if files.csv_header_problem(first, required=header, exact=True) is not None:
            raise StudyMismatchError(f"{path}: its columns are not this study's "
                                     f"({shorten(first)}); use `new` to start the folder "
                                     "over, or another `out`")
        for cells in reader:
            if len(cells) != len(header) or row_checksum(cells[:-1]) != cells[-1] \
                    or cells[0] in rows:
                dropped += 1
                continue
            rows[cells[0]] = dict(zip(header, cells))
    return rows, dropped


class ResultsFile:
    """``results.csv`` of one study: ``load`` keeps the whole rows (rewriting the file
    atomically without the others), ``append`` adds one row in one write, flushed to disk;
    on a full disk the cut row is taken back before the error is raised."""

    def __init__(self, path: str | Path, header: Sequence[str]) -> None:
        self.path = Path(path)
        self.header = [*header, CHECKSUM]
        self.rows: dict[str, dict[str, str]] = {}
        self._handle: TextIO | None = None

    def load(self) -> int:
        """Reads the whole rows; returns how many lines were dropped."""
        if not self.path.exists() or b"\n" not in self.path.read_bytes()[:1 << 16]:
            # New, empty, or cut inside its header: nothing was complete in it.
            self.rows = {}
            files.write_text(self.path, self._head())
            return 0
        self.rows, dropped = whole_rows(self.path, self.header)
        if dropped or not self.path.read_bytes().endswith(b"\n"):
            files.write_text(self.path, self._head() + "".join(
                _line(self.header, row) for row in self.rows.values()))
        return dropped

    def _head(self) -> str:
        buffer = io.StringIO()
        csv.writer(buffer, lineterminator="\n").writerow(self.header)
        return buffer.getvalue()

    def append(self, row: dict[str, Any]) -> None:
        """Adds ``row`` (column -> value; "run" its id) in one write, flushed to disk."""
        if self._handle is None:
            self._handle = open(self.path, "a", newline="")  # noqa: SIM115 (closed in close)
        line = _line(self.header, row)
        offset = self._handle.tell()
        try:
            self._handle.write(line)
            self._handle.flush()
            os.fsync(self._handle.fileno())
        except OSError as error:
            self._take_back(offset)
            if error.errno is not None and files.is_disk_full(error):
                raise files.DiskFullError(error.errno, os.strerror(error.errno),
                                          str(self.path)) from None
            raise
        self.rows[row["run"]] = dict(zip(self.header, next(csv.reader([line]))))

    def _take_back(self, offset: int) -> None:
        """Truncates a row a failed write left cut (truncating frees space: it works on a
        full disk)."""
        try:
            if self._handle is not None:
                self._handle.close()
        except OSError:
            pass
        self._handle = None
        with contextlib.suppress(OSError):
            os.truncate(self.path, offset)

    def close(self) -> None:
        """Closes the file (appending opens it again)."""
        if self._handle is not None:
            self._handle.close()
            self._handle = None


@contextlib.contextmanager
def folder_lock(folder: str | Path) -> Iterator[None]:
    """Holds ``folder/.lock`` (``fcntl.flock``) for one writer; ValueError naming the process
    that holds it otherwise. The lock goes with the process, however it ends."""
    path = Path(folder) / ".lock"
    descriptor = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        fcntl.flock(descriptor, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        holder = os.pread(descriptor, 64, 0).decode(errors="replace").strip() or "unknown"
        os.close(descriptor)
        raise ValueError(f"{folder} is in use by another sweep (process {holder}): wait for "
                         "it to end, or use another `out`") from None
    try:
        os.ftruncate(descriptor, 0)
        os.pwrite(descriptor, f"{os.getpid()}\n".encode(), 0)
    except OSError as error:  # a full disk: one line (nothing written yet), not a traceback
        fcntl.flock(descriptor, fcntl.LOCK_UN)
        os.close(descriptor)
        if files.is_disk_full(error):
            raise files.DiskFullError(error.errno, error.strerror, str(path)) from None
        raise
    try:
        yield
    finally:
        with contextlib.suppress(OSError):
            os.ftruncate(descriptor, 0)
        fcntl.flock(descriptor, fcntl.LOCK_UN)
        os.close(descriptor)


def _differences(old: Any, new: Any, prefix: str = "") -> list[tuple[str, Any, Any]]:
    """Dotted paths where two resolved specs differ, with both values."""
    if isinstance(old, dict) and isinstance(new, dict):
        found: list[tuple[str, Any, Any]] = []
        for key in list(old) + [k for k in new if k not in old]:
            path = f"{prefix}{key}"
            if key not in old or key not in new:
                found.append((path, old.get(key, "(absent)"), new.get(key, "(absent)")))
            else:
                found.extend(_differences(old[key], new[key], f"{path}."))
        return found
    return [] if old == new else [(prefix.rstrip("."), old, new)]


STUDY_FILE = "sweep.yaml"


def bind_folder(folder: str | Path, resolved: dict[str, Any], digest: str, *, new: bool = False,
                log: Callable[[str], None] = print) -> None:
    """Binds ``folder`` to the study ``resolved`` (hash ``digest``): a new folder gets
    ``sweep.yaml``; the same study resumes; another study is refused naming what differs,
    unless ``new``, which moves the old study's files to ``previous-<date>/`` first. Call
    under ``folder_lock``."""
    folder = Path(folder)
    study = folder / STUDY_FILE
    results = folder / "results.csv"
    if study.exists():
        old, _ = files.read_yaml(study, "study file")
        old = old if isinstance(old, dict) else {}
        same = old.get("sha256") == digest and old.get("study") == resolved
        if not same and not new:
            differ = _differences(old.get("study", {}), resolved) or [("sha256",
                                                                       old.get("sha256"),
                                                                       digest)]
            path, was, now = differ[0]
            more = f" (and {len(differ) - 1} more)" if len(differ) > 1 else ""
            raise StudyMismatchError(
                f"{folder} holds another study: {path} differs (there {shorten(was)}, here "
                f"{shorten(now)}){more}; rerun with `new` to start the folder over (the old "
                "results are kept under previous-<date>/), or use another `out`")
        if same:
            return
    elif results.exists() and not new:
        raise StudyMismatchError(f"{folder} holds results.csv without {STUDY_FILE} (an older "
                                 "gsp-drake's sweep): use `new` to start the folder over, or "
                                 "another `out`")
    if study.exists() or results.exists():
        stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
        kept = folder / f"previous-{stamp}"
        kept.mkdir()
        for entry in sorted(folder.iterdir()):
            if entry.is_file() and entry.name != ".lock" and not entry.name.startswith("."):
                entry.rename(kept / entry.name)
        log(f"`new`: the previous study's files are in {kept}")
    files.write_text(study, yaml.safe_dump({"sha256": digest, "study": resolved},
                                           sort_keys=False))
