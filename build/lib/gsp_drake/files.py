"""Writing output files atomically: each file appears whole or not at all (a crash or Ctrl-C
leaves the previous version or none, never a truncated one)."""

import contextlib
import json
import os
import tempfile
from pathlib import Path

import numpy as np

_UMASK = os.umask(0)
os.umask(_UMASK)


@contextlib.contextmanager
def atomic_path(path):
    """Yields a temporary path beside ``path``; moves it onto ``path`` if the block succeeds,
    removes it otherwise."""
    path = Path(path)
    handle, temporary = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.",
                                         suffix=path.suffix)
    os.close(handle)
    try:
        yield Path(temporary)
        os.chmod(temporary, 0o666 & ~_UMASK)  # mkstemp makes it private; give it the usual
        os.replace(temporary, path)
    finally:
        if os.path.exists(temporary):
            os.unlink(temporary)


def write_text(path, text):
    with atomic_path(path) as temporary:
        temporary.write_text(text)


def write_json(path, data):
    write_text(path, json.dumps(data, indent=1, allow_nan=False) + "\n")


def save_npz(path, **arrays):
    with atomic_path(path) as temporary:
        np.savez_compressed(temporary, **arrays)


def save_figure(figure, path, **options):
    with atomic_path(path) as temporary:
        figure.savefig(temporary, format=Path(path).suffix.lstrip(".") or "png", **options)


def writable_folder(path, what="--out"):
    """Creates ``path`` if needed and checks a file can be written there; ValueError naming
    the folder and the reason otherwise (before any work starts)."""
    path = Path(path)
    try:
        path.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=path, prefix=".gsp-drake-probe-"):
            pass
    except OSError as error:
        raise ValueError(f"{what} {path}: cannot write there ({error.strerror or error})") \
            from None
    return path
