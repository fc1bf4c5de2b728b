"""The paper reproduced into one folder, as ``gsp-drake reproduce`` and ``gsp-drake
fk-benchmark`` do it, callable from a notebook: ``reproduce(out=...)`` runs Cases 1-3 with
the five controllers (``names.CASES`` x ``names.PAPER_CONTROLLERS``) and Case 4, and writes
metrics.json, the tables, Figs. 5-14 and the FK study's files; ``fk_benchmark(out=...)`` runs
Case 4 alone.

Each checks its input first (``InputError``); a run that diverged, or a full disk, ends in
``RunFailedError`` saying which files are whole; Ctrl-C / SIGTERM in
``ReproduceInterrupted``, which says what completed.
"""

import dataclasses
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from gsp_drake import files
from gsp_drake.errors import RunFailedError, refusing
from gsp_drake.metrics import run_metrics
from gsp_drake.paper import cases, fk_report, fk_study, tables
from gsp_drake.paper import figures as paper_figures
from gsp_drake.paper.names import CASES, PAPER_CONTROLLERS
from gsp_drake.simulation import replay
from gsp_drake.simulation.closed_loop import Run

DEFAULT_FK_POINTS = 2000
REPLAY_CASES = ("complex_trajectory", "disturbance_step")  # the proposed controller's


class ReproduceInterrupted(KeyboardInterrupt):
    """``reproduce`` stopped by Ctrl-C or SIGTERM (``signal_name``, as the interrupt that
    stopped it names itself): its message says how many runs completed and which files of
    the folder are whole."""

    def __init__(self, message: str, signal_name: str) -> None:
        super().__init__(message)
        self.signal_name = signal_name


@dataclasses.dataclass
class Reproduction:
    """A finished ``reproduce``: the folder, the 15 runs' metrics (case -> controller ->
    metrics), the FK study and the seconds it took."""

    out: Path
    metrics: dict[str, dict[str, dict]]
    fk: dict[str, Any]
    seconds: float


def _check_points(points: int, name: str) -> None:
    if isinstance(points, bool) or not isinstance(points, int) or points < 1:
        raise ValueError(f"`{name}` must be a positive integer, got {points!r}")


def reproduce(out: str | Path, *, fk_points: int = DEFAULT_FK_POINTS,
              html: bool = False) -> Reproduction:
    """Cases 1-3 with all five controllers, then Case 4 with ``fk_points`` poses, into
    ``out``: metrics.json, tables.md/csv, fig05..fig14, fk_study.* (and, with ``html``, a
    Meshcat replay of the proposed controller in Cases 2 and 3). Progress goes to stdout
    (and a bar to stderr)."""
    with refusing():
        _check_points(fk_points, "fk_points")
        folder = files.writable_folder(out, "`out`")
    print(f"reproducing the paper into {folder}: Cases 1-3 with the five controllers (15 "
          f"runs), then Case 4 ({fk_points} poses); a first run after an install compiles "
          "the numba kernels first (~20 s, cached after)", flush=True)
    start = time.perf_counter()
    metrics: dict[str, dict[str, dict]] = {}
    signals: dict[str, dict[str, dict]] = {}
    runs: dict[str, Run] = {}
    done: list[str] = []
    written: list[str] = []
    try:
        _reproduce_runs(metrics, signals, done, start, runs)
        files.write_json(folder / "metrics.json", metrics)
        written.append("metrics.json")
        tables.write_tables(metrics, folder)
        written.append("tables.md/csv")
        paper_figures.write_figures(signals, folder)
        written.append("fig05..fig14")
        if html:
            for case in REPLAY_CASES:
                replay.write_replay(runs[case], folder / f"replay_{case}.html")
                written.append(f"replay_{case}.html")
        print(f"[{time.perf_counter() - start:6.1f} s] Case 4: forward kinematics "
              f"({fk_points} points) ...", flush=True)
        fk = fk_study.run_study(points=fk_points, scipy_points=min(fk_points, 500),
                                log=lambda *_: None)
        fk_report.write_outputs(fk, folder)
    except KeyboardInterrupt as stop:
        total = len(CASES) * len(PAPER_CONTROLLERS)
        stopped = getattr(stop, "signal_name", "interrupted")
        raise ReproduceInterrupted(
            f"{stopped} after {len(done)} of {total} runs"
            f"{' (' + ', '.join(done) + ')' if done else ''}; written to {folder}: "
            f"{', '.join(written) or 'nothing'} (each file whole)", stopped) from None
    except files.DiskFullError as error:
        raise RunFailedError(f"cannot write {error.filename}: {error.strerror}; it was not "
                             f"written, and of {folder} only these are whole: "
                             f"{', '.join(written) or 'nothing'}") from None
    return Reproduction(folder, metrics, fk, time.perf_counter() - start)


def _reproduce_runs(metrics: dict, signals: dict, done: list[str], start: float,
                    runs: dict[str, Run]) -> None:
    """The 15 runs; ``runs`` keeps each case's run of the proposed controller (replays)."""
    bar = tqdm(total=len(CASES) * len(PAPER_CONTROLLERS), desc="reproduce", unit="run",
               file=sys.stderr, disable=None)
    with bar:
        for case in CASES:
            metrics[case], signals[case] = {}, {}
            for name in PAPER_CONTROLLERS:
                bar.set_postfix_str(f"{case} / {name}")
                _reproduce_one(case, name, metrics, signals, done, start, runs)
                bar.update()


def _reproduce_one(case: str, name: str, metrics: dict, signals: dict, done: list[str],
                   start: float, runs: dict[str, Run]) -> None:
    run = cases.run_scenario(case, name)
    if name == "finite_time_smc":
        runs[case] = run
    m, s = run_metrics(run)
    if m["status"] != "ok":
        raise RunFailedError(f"{case} with {name} diverged: {m['message']}")
    metrics[case][name], signals[case][name] = m, s
    done.append(f"{case}/{name}")
    tqdm.write(f"[{time.perf_counter() - start:6.1f} s] {case:<19} {name:<20} avg error "
               f"{np.mean(m['average_tracking_error_m']):.2e} m, effort "
               f"{np.mean(m['control_effort_N2s']):8.1f} N²s, wall {m['sim_wall_time_s']:.2f} s")


def fk_benchmark(out: str | Path, *, points: int = DEFAULT_FK_POINTS, seed: int = 1,
                 scipy_points: int | None = None,
                 log: Callable[[str], object] = print) -> dict[str, Any]:
    """Case 4 alone: the forward-kinematics study over ``points`` random workspace poses
    (``scipy_points`` of them also solved with scipy; default all), written to ``out``
    (fk_study.json, .png, .txt); returns the study (``fk_report.format_table`` prints it)."""
    with refusing():
        _check_points(points, "points")
        if scipy_points is not None:
            _check_points(scipy_points, "scipy_points")
        files.writable_folder(out, "`out`")
    log(f"Case 4: forward kinematics over {points} random workspace poses")
    study = fk_study.run_study(points=points, seed=seed, scipy_points=scipy_points, log=log)
    fk_report.write_outputs(study, out)
    return study
