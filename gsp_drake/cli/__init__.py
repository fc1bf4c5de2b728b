"""The gsp-drake command line: ``main(argv)`` and the top-level parser, one module per command.

Each command module has ``add_parser(sub)`` and ``run(args) -> int``, which parses, calls one
library function with keyword arguments (``gsp_drake.paper.reproduce(out=...)``,
``gsp_drake.cueing.cue(motion, out=...)``, ...) and prints what it returns. The library says
what went wrong by type: ``InputError`` (a ValueError) for an input refused before any work,
exit status 2; ``RunFailedError`` for a run that failed or diverged, exit 1; an interrupt
names its signal, exit 130 / 143. ``main`` turns each into one line, a parameter the message
quotes (`` `holdout` ``) named by the command's flag (``--holdout``) and a library function
it points to (`` `control` ``) by the command that runs it (``common.PROGRAMS``); the
library's progress and warning lines reach the terminal through ``common.say`` and
``common.warn``, which name them likewise. No library message names a flag or a command: the
command line is the only place that knows them.

Messages written into output files follow one rule: a file holds the setting in words, not a
flag (control.json's ``message`` says "give both programs the same duration", where the
command's error line says ``--duration``; ``errors.in_words``), because the file is read apart
from the command that wrote it and a notebook's call writes the same file. A file that records
the command line itself (scorecard.md's) is given it by the command.

argparse lives here only, and nothing here imports Drake, numpy or matplotlib before a
command runs (``--help`` answers at once).
"""

import argparse
import contextlib
import signal
import sys
from collections.abc import Sequence
from typing import Any

from gsp_drake.cli import (
    calibrate,
    control,
    cue,
    fk_benchmark,
    generate_model,
    hardware_sim,
    lcm_key,
    reproduce,
    score,
    simulate,
    sweep,
    tune,
    workspace,
)
from gsp_drake.cli.common import Parser, Terminated, as_flags, on_sigterm
from gsp_drake.errors import ControllerFailure, InputError, RunFailedError, shorten
from gsp_drake.resources import package_version

DESCRIPTION = ("gsp-drake: a Gough-Stewart platform in Drake. Simulate a scenario with a "
               "controller, reproduce the paper's cases, sweep parameters on Dask, score and "
               "tune controllers, study forward kinematics and the workspace, calibrate a "
               "platform's kinematics, run the station and the controller as two programs over "
               "LCM. Run 'gsp-drake COMMAND --help' for a command's options.")
# The commands, in the order ``gsp-drake --help`` lists them.
COMMANDS = (fk_benchmark, simulate, hardware_sim, control, lcm_key, reproduce, sweep, score,
            tune, workspace, cue, calibrate, generate_model)


class _TopParser(Parser):
    """The ``gsp-drake`` parser: ``calibrate MEASUREMENTS.csv`` read as ``calibrate fit
    MEASUREMENTS.csv`` (``calibrate.with_default_command``)."""

    def parse_known_args(self, args: Sequence[str] | None = None,  # type: ignore[override]
                         namespace: argparse.Namespace | None = None
                         ) -> tuple[argparse.Namespace, list[str]]:
        argv = list(sys.argv[1:] if args is None else args)
        return super().parse_known_args(calibrate.with_default_command(argv), namespace)


def build_parser() -> argparse.ArgumentParser:
    """The ``gsp-drake`` command line: a sub-command each, its ``run`` set to its handler.

    Returns:
        The parser (``tests/test_docs.py`` parses every command the docs show with it).
    """
    parser = _TopParser(prog="gsp-drake", description=DESCRIPTION)
    parser.add_argument("--version", action="version",
                        version=f"gsp-drake {package_version()}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=Parser,
                                metavar="COMMAND")
    for command in COMMANDS:
        command.add_parser(sub)
    _describe(parser)
    return parser


def _describe(parser: argparse.ArgumentParser) -> None:
    """Gives each sub-command without a ``description`` its one-line help as one (what
    ``gsp-drake COMMAND --help`` says first), down to ``calibrate plan``."""
    for action in parser._actions:
        if not isinstance(action, argparse._SubParsersAction):
            continue
        helps = {choice.dest: choice.help for choice in action._choices_actions}
        for name, command in action.choices.items():
            line = helps.get(name)
            if not command.description and line:
                command.description = f"{line[0].upper()}{line[1:]}."
            _describe(command)


def _status(stop: SystemExit) -> int:
    """A ``SystemExit``'s exit status (argparse's 0 or 2, a command's own)."""
    code: Any = stop.code
    return code if isinstance(code, int) else 0 if code is None else 1


def main(argv: list[str] | None = None) -> int:
    """Runs ``gsp-drake ARGV`` (default: the process's arguments).

    Args:
        argv: The arguments after ``gsp-drake``.

    Returns:
        The exit status: 0 done; 1 a run that failed or diverged, or a controller that
        failed while running (one line says why: ``ControllerFailure``); 2 a refused input,
        or a controller whose ``__init__`` raised (one line names it); 130 / 143 interrupted
        by Ctrl-C / SIGTERM. A bare ``gsp-drake`` prints its usage and the commands on
        stdout and exits 2 (a usage error, as argparse's; git's bare call exits 1).
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv:
        build_parser().print_help()
        return 2
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as stop:  # argparse's refusal (status 2) or --help (0)
        return _status(stop)
    previous = None
    with contextlib.suppress(ValueError):  # only the main thread may set a handler
        previous = signal.signal(signal.SIGTERM, on_sigterm)
    try:
        return _run(args)
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


def _say(text: str) -> None:
    print(f"gsp-drake: {text}", file=sys.stderr)


def _run(args: argparse.Namespace) -> int:
    """The command's ``run``, each way it can end said in one line with its exit status."""
    from gsp_drake import files  # numpy: loaded once a command runs, not for --help

    try:
        return args.run(args)
    except InputError as error:  # a user's mistake, refused before running
        _say(f"error: {shorten(as_flags(str(error), args.flags), 1000)}")
        return 2
    except RunFailedError as failed:  # a run that failed or diverged
        _say(shorten(as_flags(str(failed), args.flags), 1000))
        return 1
    except ControllerFailure as failed:  # a user's controller raised or gave no six forces
        _say(shorten(str(failed), 1000))
        return 1
    except files.DiskFullError as error:
        _say(f"cannot write {error.filename}: {error.strerror}; it was not written (no "
             "partial file is left)")
        return 1
    except KeyboardInterrupt as stop:  # what completed, if the command says (else the signal)
        name = getattr(stop, "signal_name", "interrupted")
        _say(str(stop) or name)
        return 143 if name == Terminated.signal_name else 130
    except SystemExit as stop:
        return _status(stop)


if __name__ == "__main__":
    sys.exit(main())
