"""``gsp-drake score``: controllers scored on the paper's battery, on Dask
(``gsp_drake.scoring.battery.run_battery`` and ``scorecard.write_scorecard``)."""

import argparse
import time
from pathlib import Path
from typing import Any

from gsp_drake.cli.common import Subparsers, add_cluster_arguments, cluster_run, finish, given
from gsp_drake.errors import refusing


def add_parser(sub: Subparsers) -> argparse.ArgumentParser:
    """Adds ``score`` to the CLI's sub-commands."""
    parser = sub.add_parser("score", help="score controllers on the paper's battery (Dask)")
    parser.add_argument("--controller", action="append", required=True, metavar="CONTROLLER",
                        help="a shipped name or package.module:Class; repeat for several")
    parser.add_argument("--parameters", action="append", metavar="FILE",
                        help="a parameters YAML (as gsp-drake tune writes); repeatable")
    parser.add_argument("--scenario-text", metavar="YAML",
                        help="a YAML mapping written over every battery scenario, e.g. "
                             "'{drives: {kind: electric}}'")
    parser.add_argument("--out", required=True)
    add_cluster_arguments(parser)
    parser.add_argument("--html", action="store_true",
                        help="also write a Meshcat replay of each scored controller in Case 3")
    return finish(parser, run)


def _check(args: argparse.Namespace) -> tuple[list[str], dict[str, dict[str, Any]], Path]:
    """(the controllers, their parameters, the folder): every battery sweep checked before
    any run (ValueError)."""
    from gsp_drake import files
    from gsp_drake.control.registry import read_parameters_file
    from gsp_drake.scoring import battery
    from gsp_drake.sweeps import sweep

    controllers = list(dict.fromkeys(args.controller))
    if len(controllers) != len(args.controller):
        raise ValueError("--controller: a controller is named twice")
    parameters: dict[str, dict[str, Any]] = {}
    for path in args.parameters or []:
        target, values = read_parameters_file(
            path, controllers[0] if len(controllers) == 1 else None)
        if target is None or target not in controllers:
            raise ValueError(f"parameters file {path}: is for {target!r}, which is not "
                             "scored (--controller)")
        parameters[target] = values
    for controller in controllers:  # every battery sweep checked before any run
        battery.battery_sweeps(controller, parameters=parameters.get(controller),
                               scenario_overlay=args.scenario_text)
    if args.scheduler is not None:
        sweep.check_address(args.scheduler)
    return controllers, parameters, files.writable_folder(args.out)


def run(args: argparse.Namespace) -> int:
    """Runs (or resumes) the battery, writes the scorecard and prints it."""
    from gsp_drake.scoring import battery, scorecard

    with refusing():
        controllers, parameters, out = _check(args)
    start = time.perf_counter()
    with cluster_run():
        cards = battery.run_battery(controllers, out, parameters=parameters,
                                    workers=args.workers, scheduler=args.scheduler,
                                    scenario_overlay=args.scenario_text,
                                    **given(scheduler_timeout=args.scheduler_timeout))
    command = "gsp-drake score " + " ".join(f"--controller {c}" for c in controllers) + (
        f" --scenario-text '{args.scenario_text}'" if args.scenario_text else "")
    # The shipped reference rows are of the standard battery: not beside an overlaid one.
    written = scorecard.write_scorecard(cards, out, command=command,
                                        reference=[] if args.scenario_text else None)
    if args.html:
        written += _replays(cards, parameters, out, args.scenario_text)
    print((out / "scorecard.md").read_text())
    print(f"[{time.perf_counter() - start:.1f} s] wrote {', '.join(str(w) for w in written)}")
    return 0


def _replays(cards: list, parameters: dict[str, dict[str, Any]], out: Path,
             overlay: str | None) -> list[Path]:
    """A Meshcat replay of each scored controller in Case 3."""
    from gsp_drake.control.registry import make_controller
    from gsp_drake.scoring import battery
    from gsp_drake.simulation import replay
    from gsp_drake.simulation.closed_loop import build_closed_loop, simulate
    from gsp_drake.simulation.scenarios import load_scenario

    written = []
    for card in cards:
        loop = build_closed_loop(load_scenario("disturbance_step", overlay=overlay),
                                 make_controller(card.controller,
                                                 **parameters.get(card.controller, {})))
        path = out / f"replay_{battery.folder_name(card.controller)}_case3.html"
        replay.write_replay(simulate(loop), path)
        written.append(path)
    return written
