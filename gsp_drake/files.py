"""Files: the YAML a user writes, read without aliases; output files written atomically (each
appears whole or not at all: a crash or Ctrl-C leaves the previous version or none, never a
truncated one); the one check of a CSV file's header."""

import contextlib
import dataclasses
import errno
import json
import os
import re
import tempfile
import typing
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from gsp_drake.errors import one_line

MAX_YAML_BYTES = 10 * 1024 ** 2  # a scenario, geometry or spec file is a few KB


MAX_YAML_DEPTH = 100  # nesting levels; a scenario nests 5, and PyYAML recurses per level


class _NoAliasLoader(yaml.SafeLoader):
    """PyYAML's safe loader, refusing aliases: ``*name`` copies a node, and a 1 KB file of
    nested aliases expands to gigabytes (drake's loader expands them too); and nesting over
    ``MAX_YAML_DEPTH`` levels (its composer recurses: 5000 levels were a RecursionError)."""

    _depth = 0

    def compose_node(self, parent: Any, index: Any) -> Any:
        if self.check_event(yaml.AliasEvent):
            event = self.peek_event()
            raise yaml.constructor.ConstructorError(
                None, None, f"YAML aliases (*{event.anchor}) are not accepted",
                event.start_mark)
        if self._depth >= MAX_YAML_DEPTH:
            raise yaml.constructor.ConstructorError(
                None, None, f"nested more than {MAX_YAML_DEPTH} levels deep",
                self.peek_event().start_mark)
        self._depth += 1
        try:
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1


# YAML 1.1 (PyYAML) reads a float only with a dot and a signed exponent: `1e6`, `1e+6` and
# `1.0e6` are strings there, numbers in YAML 1.2 and in drake's loader. The 1.2 form reads as a
# float in every file the package reads (appended: ints, `.inf` and 1.1 floats keep their
# resolvers; a quoted '1e6' stays a string).
_YAML12_FLOAT = re.compile(r"^[-+]?(?:\.[0-9]+|[0-9]+(?:\.[0-9]*)?)(?:[eE][-+]?[0-9]+)?$")
_NoAliasLoader.add_implicit_resolver("tag:yaml.org,2002:float", _YAML12_FLOAT,
                                     list("-+0123456789."))


def parse_yaml(text: str, what: str) -> Any:
    """The data of a YAML text (aliases refused); ValueError naming ``what`` and where."""
    try:
        return yaml.load(text, Loader=_NoAliasLoader)  # noqa: S506 (a safe loader)
    except yaml.YAMLError as error:
        raise ValueError(f"malformed {what}: {one_line(error)}") from None


def read_input_text(path: str | os.PathLike[str], what: str, max_bytes: int) -> str:
    """The text of a file a user gave, at most ``max_bytes``; ValueError naming ``what``, the
    file and the problem (missing, unreadable, too large, not text)."""
    path = Path(path)
    try:
        size = path.stat().st_size
        if size > max_bytes:
            raise ValueError(f"{what} {path}: {size} bytes, more than the {max_bytes} bytes "
                             "this input may have")
        return path.read_text()
    except OSError as error:
        raise ValueError(f"cannot read the {what} {path}: {error.strerror or error}") \
            from None
    except UnicodeDecodeError:
        raise ValueError(f"{what} {path}: not a text file") from None


def read_yaml(path: str | os.PathLike[str], what: str) -> tuple[Any, str]:
    """(data, text) of a YAML file a user gave (aliases refused, size bounded); ValueError
    naming ``what``, the file and the problem. Hand ``text`` to drake's ``yaml_load_typed``
    (``data=``) only after this check."""
    text = read_input_text(path, what, MAX_YAML_BYTES)
    return parse_yaml(text, f"{what} {path}"), text


DISK_FULL = (errno.ENOSPC, errno.EDQUOT)


def is_disk_full(error: BaseException) -> bool:
    """Whether an OSError is a full disk or an exhausted quota."""
    return isinstance(error, OSError) and error.errno in DISK_FULL


class DiskFullError(OSError):
    """No space (or no quota) left writing ``filename``: that file was not written (an
    atomic file keeps its previous version or stays absent; a results row is taken back)."""

_UMASK = os.umask(0)
os.umask(_UMASK)


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Yields a temporary path beside ``path``; moves it onto ``path`` if the block succeeds,
    removes it otherwise."""
    path = Path(path)
    try:
        handle, temporary = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.",
                                             suffix=path.suffix)
    except OSError as error:
        if is_disk_full(error):
            raise DiskFullError(error.errno, os.strerror(typing.cast(int, error.errno)),
                                str(path)) from None
        raise
    os.close(handle)
    try:
        yield Path(temporary)
        os.chmod(temporary, 0o666 & ~_UMASK)  # mkstemp makes it private; give it the usual
        os.replace(temporary, path)
    except OSError as error:
        if is_disk_full(error) and not isinstance(error, DiskFullError):
            raise DiskFullError(error.errno, os.strerror(typing.cast(int, error.errno)),
                                str(path)) from None
        raise
    finally:
        if os.path.exists(temporary):
            os.unlink(temporary)


def write_text(path: str | os.PathLike[str], text: str) -> None:
    with atomic_path(path) as temporary:
        temporary.write_text(text)


def write_json(path: str | os.PathLike[str], data: Any) -> None:
    write_text(path, json.dumps(data, indent=1, allow_nan=False) + "\n")


def save_npz(path: str | os.PathLike[str], **arrays: Any) -> None:
    with atomic_path(path) as temporary:
        np.savez_compressed(temporary, **arrays)


def save_figure(figure: Any, path: str | os.PathLike[str], **options: Any) -> None:
    with atomic_path(path) as temporary:
        figure.savefig(temporary, format=Path(path).suffix.lstrip(".") or "png", **options)


def writable_folder(path: str | os.PathLike[str], what: str = "`out`") -> Path:
    """Creates ``path`` if needed and checks a file can be written there; ValueError naming
    the folder (as ``what``: the parameter that gave it, in backticks) and the reason
    otherwise (before any work starts)."""
    path = Path(path)
    try:
        path.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=path, prefix=".gsp-drake-probe-"):
            pass
    except OSError as error:
        raise ValueError(f"{what} {path}: cannot write there ({error.strerror or error})") \
            from None
    return path


@dataclasses.dataclass(frozen=True)
class HeaderProblem:
    """What is wrong with a CSV file's header: ``kind`` "duplicated" (``names``: a column
    named twice), "missing" (the required columns it lacks, in their order), "unknown" (its
    columns that are not allowed, in its order) or "columns" (not the exact header asked
    for)."""

    kind: str
    names: list[str]


def csv_header_problem(header: Sequence[str], *, required: Sequence[str],
                       allowed: Sequence[str] | None = None, exact: bool = False
                       ) -> HeaderProblem | None:
    """The first problem of a CSV ``header`` (its column names), or None: a column named
    twice (an unnamed column counts only where every column must be ``allowed``), a
    ``required`` column missing, a column not ``allowed`` (None: other columns are ignored);
    with ``exact``, any header but ``required`` itself, in its order. The one check of the
    package's CSV readers (motion files, calibration measurements and poses, a sweep's
    results); each words its own refusal."""
    header = list(header)
    if exact:
        return None if header == list(required) else HeaderProblem("columns", header)
    duplicated = sorted({name for name in header if header.count(name) > 1 and
                         (name or allowed is not None)})
    if duplicated:
        return HeaderProblem("duplicated", duplicated[:1])
    missing = [name for name in required if name not in header]
    if missing:
        return HeaderProblem("missing", missing)
    unknown = [] if allowed is None else [name for name in header if name not in allowed]
    return HeaderProblem("unknown", unknown) if unknown else None
