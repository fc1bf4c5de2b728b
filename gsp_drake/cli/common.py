"""What the commands share: the parser whose refusals are one line, the one set of argparse
number types, SIGTERM as an interrupt, the sweep engine's failures in one line, and the
library's parameter names shown as flags.

Light on purpose: this module and every command module import only the standard library and
light parts of gsp_drake at the top (``gsp-drake --help`` loads no Drake, numpy, matplotlib
or Dask); a command's ``run`` imports what it needs.
"""

import argparse
import contextlib
import json
import math
import re
import sys
from collections.abc import Callable, Iterator, Mapping
from types import FrameType
from typing import TYPE_CHECKING, Any, NoReturn, TypeVar

from gsp_drake.errors import RunFailedError

Number = TypeVar("Number", int, float)
Run = Callable[[argparse.Namespace], int]
if TYPE_CHECKING:  # what ``add_subparsers`` returns (its class is argparse's own)
    Subparsers = argparse._SubParsersAction[argparse.ArgumentParser]
else:
    Subparsers = Any


class Terminated(KeyboardInterrupt):
    """SIGTERM, handled as Ctrl-C is (each command says what completed; files stay whole)."""

    signal_name = "terminated (SIGTERM)"


def on_sigterm(signum: int, frame: FrameType | None) -> None:
    """The SIGTERM handler while a command runs: raises ``Terminated``."""
    raise Terminated()


class Parser(argparse.ArgumentParser):
    """argparse with its refusals in one line (no usage block): ``gsp-drake: error: ...``."""

    def error(self, message: str) -> NoReturn:
        command = self.prog.split()[-1]  # the sub-command's name; none for gsp-drake's own
        where = f"{command}: " if " " in self.prog else ""
        self.exit(2, f"gsp-drake: error: {where}{message}\n")


# ---------------------------------------------------------------- the number types


def _number(text: str, convert: Callable[[str], Number], accept: Callable[[Number], bool],
            what: str, *, quote: bool = False) -> Number:
    """``convert(text)`` if ``accept`` takes it, else argparse's refusal "must be WHAT, got
    TEXT"."""
    try:
        value = convert(text)
    except ValueError:
        value = None
    if value is None or not accept(value):
        raise argparse.ArgumentTypeError(f"must be {what}, got {repr(text) if quote else text}")
    return value


def positive_float(text: str) -> float:
    """A finite number > 0."""
    return _number(text, float, lambda v: math.isfinite(v) and v > 0, "a positive number")


def positive_int(text: str) -> int:
    """An integer >= 1."""
    return _number(text, int, lambda v: v >= 1, "a positive integer")


def non_negative_float(text: str) -> float:
    """A finite number >= 0."""
    return _number(text, float, lambda v: math.isfinite(v) and v >= 0, "a number >= 0",
                   quote=True)


def non_negative_int(text: str) -> int:
    """An integer >= 0 (a seed)."""
    return _number(text, int, lambda v: v >= 0, "a non-negative integer")


def fraction(text: str) -> float:
    """A number in [0, 1) (a share)."""
    return _number(text, float, lambda v: 0 <= v < 1, "a number in [0, 1)")


# ---------------------------------------------------------------- options and messages


def given(**options: Any) -> dict[str, Any]:
    """The options the user gave (not None): what a command passes on, so that the library's
    defaults apply to the others (``--help`` states them without importing the library)."""
    return {name: value for name, value in options.items() if value is not None}


# The library's functions its messages point to (`` `control` ``), shown as the command that
# runs them: the programs' guidance ("is `control` running on that bus?") names a command
# only here.
PROGRAMS = {"control": "gsp-drake control", "hardware_sim": "gsp-drake hardware-sim",
            "simulate_over_lcm": "gsp-drake simulate --over-lcm",
            "write_key": "gsp-drake lcm-key FILE"}


def finish(parser: argparse.ArgumentParser, run: Run, **flags: str) -> argparse.ArgumentParser:
    """Sets the command's ``run`` and ``flags``: what each name the library quotes is called
    here (each option's destination -> its flag, ``PROGRAMS``, and ``flags`` for library
    parameters named otherwise: ``key_file="--key"``)."""
    named = {action.dest: max(action.option_strings, key=len) for action in parser._actions
             if action.option_strings and action.dest != "help"}
    parser.set_defaults(run=run, flags={**PROGRAMS, **named, **flags})
    return parser


_QUOTED = re.compile(r"`([A-Za-z_]\w*)`")


def as_flags(message: str, flags: Mapping[str, str]) -> str:
    """A library message with each parameter it quotes (`` `holdout` ``) named by its flag
    (``--holdout``); a name that is no flag of the command keeps its quotes."""
    return _QUOTED.sub(lambda match: flags.get(match.group(1), match.group(0)), message)


def warn(args: argparse.Namespace) -> Callable[[str], None]:
    """The library's ``warn`` for this command: ``gsp-drake: LINE`` on stderr, flags named."""

    def line_err(line: str) -> None:
        print(f"gsp-drake: {as_flags(line, args.flags)}", file=sys.stderr, flush=True)

    return line_err


def say(args: argparse.Namespace, *, prefix: str = "") -> Callable[[str], None]:
    """The library's ``log`` (or ``say``) for this command: ``PREFIX LINE`` on stdout, flags
    named (a sweep's ``note: --workers 9 is more than ...``)."""

    def line_out(line: str) -> None:
        print(f"{prefix}{as_flags(line, args.flags)}", flush=True)

    return line_out


def add_verbose_argument(parser: argparse.ArgumentParser, what: str) -> None:
    """--verbose: the full JSON (``what``) instead of the short summary printed by default."""
    parser.add_argument("--verbose", action="store_true",
                        help=f"print the full {what} as JSON (default: a short summary of "
                             "the key metrics and the files written)")


def print_json(data: Mapping[str, Any]) -> None:
    """``data`` as indented JSON on stdout (what --verbose prints)."""
    print(json.dumps(data, indent=1))


def add_key_arguments(parser: argparse.ArgumentParser) -> None:
    """--key and --insecure: the bus's shared key (or none, said so)."""
    parser.add_argument("--key", metavar="FILE", default=None,
                        help="the link's key file (gsp-drake lcm-key FILE writes one): every "
                             "message is signed and checked with it; needed over udpm:// "
                             "(default: none)")
    parser.add_argument("--insecure", action="store_true",
                        help="run over udpm:// without a key (any process on the host can "
                             "then command the platform; a warning says so)")


def add_cluster_arguments(parser: argparse.ArgumentParser) -> None:
    """--workers, --scheduler and --scheduler-timeout: where a study's runs go."""
    parser.add_argument("--workers", type=positive_int, default=None,
                        help="local worker processes (default: one per core)")
    parser.add_argument("--scheduler", default=None, metavar="ADDRESS",
                        help="an existing Dask scheduler (tcp://HOST:PORT) instead of a local "
                             "cluster (default: a local cluster of --workers)")
    parser.add_argument("--scheduler-timeout", type=positive_float, default=None,
                        metavar="SECONDS",
                        help="how long to try to reach --scheduler (default 10 s)")


@contextlib.contextmanager
def cluster_run() -> Iterator[None]:
    """Runs on the sweep engine: a full disk in one line that says how to resume, exit 1 (the
    library's refusals are ``InputError``, exit 2, and an unreachable scheduler is a
    ``RunFailedError``, exit 1; Ctrl-C / SIGTERM: ``main`` says what completed, exit 130 /
    143)."""
    from gsp_drake import files

    try:
        yield
    except files.DiskFullError as error:
        raise RunFailedError(f"cannot write {error.filename}: {error.strerror}; nothing partial "
                             f"is kept (results.csv holds whole rows only): free space and "
                             "rerun the same command to resume") from None
