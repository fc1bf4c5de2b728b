"""The errors gsp-drake raises on purpose, besides ``ValueError`` for bad input."""

import contextlib
import re
from collections.abc import Iterator
from typing import Any


class DivergenceError(RuntimeError):
    """A run that left the physical or numerical regime it is valid in: raised by the loop's
    systems at the step it happens (``time``, s) with the ``signal`` that showed it
    ("loop_closure_gaps", "leg_forces", "pose_estimate", ...). ``simulate`` records it as the
    run's status; nothing after it is taken as a result."""

    def __init__(self, message: str, time: float, signal: str) -> None:
        super().__init__(message)
        self.time = float(time)
        self.signal = signal


class ControllerFailure(Exception):  # noqa: N818 (a failure, named as callers catch it)
    """A controller's own code failed while running: its ``forces`` (or its periodic update)
    raised, or gave anything but six finite numbers from finite inputs. Raised by the
    ``LegController`` at the step it happens; not a divergence of the loop (``simulate`` does
    not catch it), a bug of the controller. Its message is one line::

        controller 'mypkg.control:Mine' failed at status 20 (t = 0.02 s): ValueError: boom

    Attributes:
        controller: the controller's reference (the registry's name, or its class name).
        step: the control step it failed at, round(t / the loop's time step); None for a
            controller outside a closed loop (no time step known).
        t: the time it failed at (s).
        problem: what went wrong ("ValueError: boom", "returned 3 forces, expected 6", ...).
    """

    def __init__(self, controller: str, step: int | None, t: float, problem: str) -> None:
        self.controller, self.step, self.t, self.problem = controller, step, float(t), problem
        where = f"t = {self.t:.6g} s" if step is None else \
            f"status {step} (t = {self.t:.6g} s)"
        super().__init__(f"controller {controller!r} failed at {where}: {problem}")

    def __reduce__(self) -> tuple[type, tuple[str, int | None, float, str]]:
        # picklable (a Dask worker sends it back) with its fields
        return type(self), (self.controller, self.step, self.t, self.problem)


def described(error: BaseException) -> str:
    """``"TypeName: its message's first line"`` (the type alone for an empty message): a
    user's code's error quoted in one line."""
    name = type(error).__name__
    return f"{name}: {one_line(error)}" if str(error).strip() else name


MAX_VALUE_CHARS = 200  # a value quoted in a message is cut here (a YAML alias can be huge)


def shorten(value: Any, limit: int = MAX_VALUE_CHARS) -> str:
    """``repr(value)`` (or a text as it is) cut at ``limit`` characters, saying how long it
    was: error messages quote the user's values, which may be megabytes."""
    text = value if isinstance(value, str) else repr(value)
    if len(text) <= limit:
        return text
    return f"{text[:limit]}… ({len(text)} characters)"


def one_line(error: BaseException) -> str:
    """A loader's error (pydrake's YAML reader, PyYAML, numpy) in one line: for a YAML syntax
    error the problem and where, else the message's first line."""
    problem, mark = getattr(error, "problem", None), getattr(error, "problem_mark", None)
    if problem and mark is not None:
        return f"{problem} at line {mark.line + 1}, column {mark.column + 1}"
    text = str(error).strip()
    return shorten(text.splitlines()[0], 4 * MAX_VALUE_CHARS) if text else \
        type(error).__name__


class InputError(ValueError):
    """An input refused before any work started (a file that cannot be read, a value out of
    range, a folder that cannot be written), in one line; the command line says it with exit
    status 2. The entry functions (``gsp_drake.paper.reproduce``, ``gsp_drake.cueing.cue``,
    ...) raise it for what they check before they start, so that a ``ValueError`` later in a
    run stays what it is, a bug. A parameter it names is quoted in backticks (`` `holdout` ``),
    which the command line shows as the flag that sets it (``--holdout``)."""


_QUOTED = re.compile(r"`([A-Za-z_]\w*)`")


def in_words(message: str) -> str:
    """A message with each parameter it quotes in backticks said in words (`` `key_file` ``
    -> "key file"): how a message written into an output file names a setting, since the file
    is read apart from the call or command that wrote it."""
    return _QUOTED.sub(lambda match: match.group(1).replace("_", " "), message)


class RunFailedError(RuntimeError):
    """A run that started and then failed or diverged, its files written as far as it went:
    a result, said in one line (the command line: exit status 1)."""


@contextlib.contextmanager
def refusing() -> Iterator[None]:
    """Checks of a caller's input: a ``ValueError`` inside leaves as an ``InputError`` with
    the same message."""
    try:
        yield
    except InputError:
        raise
    except ValueError as error:
        raise InputError(str(error)) from error
