"""Sweeps and Monte Carlo studies on Dask distributed (``gsp-drake sweep SPEC.yaml``).

The spec (``sweep_spec``) is read and checked once; its runs are produced lazily and sent to a
Dask cluster (a local one by default) a few per worker at a time. Each worker builds one
closed-loop Diagram per (scenario, controller, structural values) and reruns it with a new
Context for the values a Context holds (mass scale, disturbance magnitudes, controller
parameters), so its memory stays bounded. The results folder is bound to its study
(``results_file``): one writer, whole checksummed rows appended as runs finish; the same
command resumes, another study in the same folder is refused.
"""

import contextlib
import csv
import dataclasses
import json
import math
import os
import re
import sys
from collections.abc import Callable, Hashable, Iterable, Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import numpy as np
from tqdm import tqdm

from gsp_drake import files
from gsp_drake.control.registry import check_controller, resolve_controller
from gsp_drake.errors import RunFailedError, one_line, refusing
from gsp_drake.metrics import run_metrics
from gsp_drake.simulation.closed_loop import (
    ClosedLoop,
    build_closed_loop,
    holds_in_context,
    simulate,
)
from gsp_drake.simulation.scenarios import parse_scenario
from gsp_drake.sweeps.results_file import (
    ResultsFile,
    bind_folder,
    folder_lock,
    whole_rows,
)
from gsp_drake.sweeps.spec import (  # noqa: F401 (the sweep's public names)
    DEFAULT_MAX_RUNS,
    Sweep,
    Task,
    apply_values,
    controller_values,
    load_sweep,
    spec_path,
)

if TYPE_CHECKING:  # dask is imported when a sweep runs
    from dask.distributed import Client, LocalCluster

Log = Callable[[str], None]
# A study bound to its folder: (sweep, folder, results file, runs to go).
_Bound = tuple[Sweep, Path, ResultsFile, int]
# Where a run's row goes: each results file with the values it records there.
_Targets = list[tuple[ResultsFile, dict[str, Any]]]

METRICS = ("average_tracking_error_m", "convergence_time_steps", "control_effort_N2s",
           "force_total_variation_N", "peak_tracking_error_final_1s_m",
           "max_loop_closure_violation_m", "max_fk_position_error_m", "sim_wall_time_s",
           "simulated_time_s")
DEFAULT_SCHEDULER_TIMEOUT_S = 10.0
IN_FLIGHT_PER_WORKER = 4  # tasks queued per worker: the client never holds the whole sweep
_ADDRESS = re.compile(r"^(?:(tcp|tls|ws|wss|ucx)://)?(\[[0-9a-fA-F:.]+\]|[A-Za-z0-9_.-]+)"
                      r":(\d{1,5})$")


class SchedulerError(RunFailedError):
    """The Dask scheduler could not be reached, or the cluster was lost: a failure while
    running (the command line: one line, exit 1)."""


class SweepInterrupted(KeyboardInterrupt):
    """A sweep stopped by Ctrl-C or SIGTERM: ``complete`` of ``total`` runs are in its
    results (each row whole)."""

    def __init__(self, complete: int, total: int, results: Path | str, signal_name: str
                 ) -> None:
        super().__init__(f"{signal_name}: {complete} of {total} runs complete in {results} "
                         "(each row whole); the same command resumes")
        self.complete, self.total, self.signal_name = complete, total, signal_name


def check_address(address: str) -> str:
    """A Dask scheduler address (``tcp://HOST:PORT`` or ``HOST:PORT``); ValueError
    otherwise."""
    match = _ADDRESS.match(address or "")
    if not match or not 0 < int(match.group(3)) < 65536:
        raise ValueError(f"`scheduler` {address!r}: not a scheduler address (tcp://HOST:PORT)")
    return address


def worker_count(requested: int | None, runs: int, log: Log = print) -> int:
    """Local workers: ``requested`` (default one per core) capped at the cores this process
    may use and at the number of runs, with a one-line note when capped."""
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else \
        os.cpu_count() or 1
    count = requested or cores
    if count > cores:
        log(f"note: `workers` {count} is more than the {cores} cores here: using {cores}")
        count = cores
    if count > runs:
        if requested:
            log(f"note: `workers` {count} for {runs} runs to go: using {runs}")
        count = runs
    return max(1, count)


# ----------------------------------------------------------------------------- workers
# per worker process: built Diagrams by (scenario, controller, structure)
_LOOPS: dict[tuple[str, str, str], ClosedLoop] = {}


def execute(task: Task, scenario_text: str) -> dict[str, Any]:
    """Runs one task on a worker: the cached Diagram for its structure, a new Context for its
    values. Returns the results row (a dict)."""
    base = parse_scenario(scenario_text)
    row: dict[str, Any] = {"run": task.run, "controller": task.controller,
                           "duration": base.duration, "status": "failed", "message": ""}
    row.update({k: _cell(v) for k, v in task.values.items()})
    try:
        apply_values(base, task.values)  # refuses values that make the scenario invalid
        structure = {k: v for k, v in task.values.items() if not holds_in_context(k)}
        key = (scenario_text, task.controller, json.dumps(structure, sort_keys=True))
        if key not in _LOOPS:
            _LOOPS[key] = build_closed_loop(apply_values(base, structure), task.controller)
        loop = _LOOPS[key]
        parameters = {**task.parameters, **controller_values(task.values)}
        check_controller(task.controller, parameters)  # no LeafSystem built per run
        context = loop.apply(loop.default_context(), {
            **{k: v for k, v in task.values.items() if holds_in_context(k)
               and not k.startswith("controller.")},
            **{f"controller.{k}": v for k, v in parameters.items()}})
        metrics, _ = run_metrics(simulate(loop, context))
    except Exception as error:  # a failed run is a row, not a lost sweep
        row["message"] = f"{type(error).__name__}: {one_line(error)}"
        return row
    row["status"] = metrics["status"]
    row["message"] = metrics.get("message", "")
    for name in METRICS:
        value = metrics.get(name)
        if isinstance(value, list):
            known = [v for v in value if v is not None]
            value = float(np.mean(known)) if known else None
        row[name] = "" if value is None else value
    return row


def _cell(value: Any) -> Any:
    """A value as a results cell: a list as its JSON text, anything else as it is."""
    return json.dumps(value) if isinstance(value, list) else value


# ----------------------------------------------------------------------------- client
def columns(sweep: Sweep) -> list[str]:
    """results.csv's columns (the checksum follows them)."""
    return ["run", "controller", "duration", "status", "message", *sweep.keys, *METRICS]


@dataclasses.dataclass
class SweepResult:
    """What a sweep left: its results file, the study's run count, the runs complete there by
    status, and how many ran now."""

    results: Path
    total: int
    counts: dict[str, int]
    ran: int


def run_sweep(spec: str | Path | Sweep, out: str | Path, workers: int | None = None,
              scheduler: str | None = None, log: Log = print, *, new: bool = False,
              max_runs: int = DEFAULT_MAX_RUNS,
              scheduler_timeout: float = DEFAULT_SCHEDULER_TIMEOUT_S,
              client: "Client | None" = None) -> Path:
    """Runs (or resumes) a sweep (a spec path or name, or a loaded ``Sweep``) into ``out``;
    returns the path of results.csv. ``client``: an existing Dask client to use (not
    closed)."""
    return sweep_study(spec, out, workers=workers, scheduler=scheduler, log=log, new=new,
                       max_runs=max_runs, scheduler_timeout=scheduler_timeout,
                       client=client).results


def sweep_study(spec: str | Path | Sweep, out: str | Path, *, workers: int | None = None,
                scheduler: str | None = None, log: Log = print, new: bool = False,
                max_runs: int = DEFAULT_MAX_RUNS,
                scheduler_timeout: float = DEFAULT_SCHEDULER_TIMEOUT_S,
                client: "Client | None" = None) -> SweepResult:
    """Runs (or resumes) a sweep (a spec path or a shipped spec's name, or a loaded ``Sweep``)
    into ``out``, what ``gsp-drake sweep`` calls; returns the ``SweepResult``. The spec, the
    cluster's options and the folder (writable, not in use, not another study's unless
    ``new``) are checked before any run (``InputError``); an unreachable or lost scheduler is
    a ``SchedulerError`` (a ``RunFailedError``); Ctrl-C / SIGTERM a ``SweepInterrupted``.
    ``log``: where its progress lines go (a parameter in backticks, ```new```)."""
    with refusing():
        sweep = spec if isinstance(spec, Sweep) else load_sweep(spec, max_runs=max_runs)
    return run_studies([(sweep, out)], workers=workers, scheduler=scheduler, log=log, new=new,
                       scheduler_timeout=scheduler_timeout, client=client)[0]


def run_studies(jobs: Iterable[tuple[Sweep, str | Path]], *, workers: int | None = None,
                scheduler: str | None = None, log: Log = print, new: bool = False,
                scheduler_timeout: float = DEFAULT_SCHEDULER_TIMEOUT_S,
                client: "Client | None" = None, plots: bool = True) -> list[SweepResult]:
    """Runs (or resumes) several sweeps, ``jobs`` = [(Sweep, folder)], on one Dask cluster,
    their runs interleaved; a run that two of them share (the same id) runs once and is
    written to both. Returns a ``SweepResult`` per job. The options and each folder are
    checked, locked and bound before any run (``InputError``)."""
    with refusing():
        if scheduler is not None:
            check_address(scheduler)
        if not (math.isfinite(scheduler_timeout) and scheduler_timeout > 0):
            raise ValueError(f"`scheduler_timeout` must be positive, got {scheduler_timeout}")
    with contextlib.ExitStack() as stack:
        with refusing():
            bound = [_bind(stack, sweep, path, new=new, log=log) for sweep, path in jobs]
        todo_count = sum(b[3] for b in bound)
        if todo_count:
            _run_todo(bound, todo_count, workers, scheduler, scheduler_timeout, client, log)
    found = []
    for sweep, out, results, todo in bound:
        if plots:
            write_plots(results.path, sweep, out)
        counts = {status: 0 for status in ("ok", "diverged", "failed")}
        for row in results.rows.values():
            counts[row["status"]] = counts.get(row["status"], 0) + 1
        found.append(SweepResult(results.path, sweep.run_count, counts, todo))
    return found


def _bind(stack: contextlib.ExitStack, sweep: Sweep, path: str | Path, *, new: bool,
          log: Log) -> _Bound:
    """One job's folder: checked writable, locked and bound to its study (the lock and the
    results file held by ``stack``), its results loaded; says how many runs are to go."""
    out = files.writable_folder(path)
    results = ResultsFile(out / "results.csv", columns(sweep))
    stack.enter_context(folder_lock(out))
    bind_folder(out, sweep.resolved, sweep.digest, new=new, log=log)
    dropped = results.load()
    stack.callback(results.close)
    if dropped:
        log(f"dropped {dropped} incomplete or repeated row(s) of {results.path}: "
            "they run again")
    todo = sum(task.run not in results.rows for task in sweep.tasks())
    log(f"sweep {sweep.spec_path.name}: {sweep.run_count} runs, "
        f"{sweep.run_count - todo} already in {results.path}, {todo} to run")
    return sweep, out, results, todo


def connect(*, workers: int | None = None, scheduler: str | None = None,
            timeout: float = DEFAULT_SCHEDULER_TIMEOUT_S, runs: int = 1, log: Log = print
            ) -> "tuple[Client, LocalCluster | None]":
    """(client, cluster): a client of the scheduler at ``scheduler`` (cluster None;
    SchedulerError if it cannot be reached within ``timeout`` s), else of a new LocalCluster of
    ``workers`` processes (``worker_count``: capped at the cores and at ``runs``). The caller
    closes both."""
    from dask.distributed import Client, LocalCluster

    if scheduler:
        try:
            return Client(scheduler, timeout=timeout), None
        except (OSError, TimeoutError) as error:
            raise SchedulerError(f"cannot reach the Dask scheduler at {scheduler} within "
                                 f"{timeout:g} s ({one_line(error)})") from None
    cluster = LocalCluster(n_workers=worker_count(workers, runs, log), threads_per_worker=1,
                           processes=True, dashboard_address=None)
    return Client(cluster), cluster


def _connect(workers: int | None, scheduler: str | None, timeout: float, runs: int, log: Log
             ) -> "tuple[Client, LocalCluster | None]":
    """``connect`` (positional; the older name)."""
    return connect(workers=workers, scheduler=scheduler, timeout=timeout, runs=runs, log=log)


def _pending_tasks(bound: list[_Bound]) -> Iterator[tuple[Task, _Targets]]:
    """(task, results files) to run, the jobs' runs interleaved, each id once."""
    seen: set[str] = set()
    streams = [((task, results) for task in sweep.tasks() if task.run not in results.rows)
               for sweep, _, results, _ in bound]
    by_id: dict[str, _Targets] = {}
    if len(bound) > 1:  # a run shared by two jobs runs once and is written to both
        for sweep, _, results, _ in bound:
            for task in sweep.tasks():
                if task.run not in results.rows:
                    by_id.setdefault(task.run, []).append((results, task.values))
            if len(by_id) > 200_000:  # too many to map: each job runs its own
                by_id = {}
                break
    while streams:
        for stream in list(streams):
            item = next(stream, None)
            if item is None:
                streams.remove(stream)
                continue
            task, results = item
            if task.run in seen:
                continue
            seen.add(task.run)
            yield task, by_id.get(task.run, [(results, task.values)])


def _run_todo(bound: list[_Bound], todo_count: int, workers: int | None, scheduler: str | None,
              timeout: float, client: "Client | None", log: Log) -> None:
    """Runs the pending tasks on ``client`` (default: one of ``connect``, closed after),
    ``IN_FLIGHT_PER_WORKER`` a worker at a time, appending each row as its run ends."""
    from dask.distributed import as_completed

    own = client is None
    cluster: LocalCluster | None = None
    if client is None:
        client, cluster = _connect(workers, scheduler, timeout, todo_count, log)
    texts = {id(results): sweep.scenario_text for sweep, _, results, _ in bound}
    todo = _pending_tasks(bound)
    in_flight = IN_FLIGHT_PER_WORKER * max(1, len(client.scheduler_info()["workers"]))
    pending = as_completed()
    targets: dict[Hashable, _Targets] = {}  # by future key
    bar = tqdm(total=todo_count, desc="sweep", unit="run", file=sys.stderr, disable=None)

    def submit(n: int) -> None:
        for _, (task, where) in zip(range(n), todo):
            future = client.submit(execute, task, scenario_text=texts[id(where[0][0])],
                                   pure=False)
            targets[future.key] = where
            pending.add(future)

    try:
        with bar:
            submit(in_flight)
            for future in pending:
                row = future.result()
                for results, values in targets.pop(future.key):
                    results.append({**row, **{k: _cell(v) for k, v in values.items()}})
                    bar.update()
                submit(1)
    except KeyboardInterrupt as stop:
        name = getattr(stop, "signal_name", "interrupted")
        complete = sum(len(results.rows) for _, _, results, _ in bound)
        total = sum(sweep.run_count for sweep, _, _, _ in bound)
        raise SweepInterrupted(complete, total, bound[0][2].path if len(bound) == 1 else
                               f"{len(bound)} results files", name) from None
    finally:
        if own:
            client.close()
            if cluster is not None:
                cluster.close()


def read_results(path: str | Path) -> list[dict[str, str]]:
    """The whole rows of a results.csv (dicts by column, checksum included)."""
    path = Path(path)
    with open(path, newline="") as handle:
        header = next(csv.reader(handle), None)
    if header is None:
        return []
    rows, _ = whole_rows(path, header)
    return list(rows.values())


# ----------------------------------------------------------------------------- plots
def write_plots(results_path: str | Path, sweep: Sweep, out: Path,
                metric: str = "average_tracking_error_m") -> list[str]:
    """A metric against one swept key (a line per controller), heatmaps for two-key grids,
    box plots of the Monte Carlo samples; PNGs in ``out``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs = {t.run for t in sweep.tasks()} if sweep.run_count <= 20_000 else None
    rows = [r for r in read_results(results_path) if runs is None or r["run"] in runs]
    labels = {c: resolve_controller(c).label for c in sweep.controllers}
    colors = {c: resolve_controller(c).color for c in sweep.controllers}
    numeric = [k for k in sweep.keys if all(_number(r.get(k)) is not None for r in rows)]
    random_keys = [k for k in sweep.keys if k not in sweep.grid_keys]
    grid_keys = [k for k in sweep.grid_keys if k in numeric]
    written = []

    def value(row: dict[str, str]) -> float:
        v = _number(row.get(metric)) if row["status"] == "ok" else None
        return np.nan if v is None else v

    if random_keys:
        fig, ax = plt.subplots(figsize=(8, 4.5))
        data = [[value(r) for r in rows if r["controller"] == c] for c in sweep.controllers]
        ax.boxplot([[v for v in d if np.isfinite(v)] or [np.nan] for d in data],
                   tick_labels=[labels[c] for c in sweep.controllers])
        ax.set(yscale="log", ylabel=metric, title=f"{metric} over the Monte Carlo samples "
               f"({', '.join(random_keys)})")
        files.save_figure(fig, out / "sweep_box.png", dpi=110)
        plt.close(fig)
        written.append("sweep_box.png")
    elif len(grid_keys) == 1:
        key = grid_keys[0]
        fig, ax = plt.subplots(figsize=(8, 4.5))
        for c in sweep.controllers:
            mine = sorted((_known_number(r[key]), value(r)) for r in rows if r["controller"] == c)
            ax.plot([m[0] for m in mine], [m[1] for m in mine], "o-",
                    color=colors[c], label=labels[c])
        ax.set(xlabel=key, ylabel=metric, yscale="log", title=f"{metric} against {key}")
        ax.grid(True, which="both", lw=0.3)
        ax.legend(fontsize=8)
        files.save_figure(fig, out / "sweep_line.png", dpi=110)
        plt.close(fig)
        written.append("sweep_line.png")
    elif len(grid_keys) >= 2:
        kx, ky = grid_keys[:2]
        xs = sorted({_known_number(r[kx]) for r in rows})
        ys = sorted({_known_number(r[ky]) for r in rows})
        fig, axes = plt.subplots(1, len(sweep.controllers),
                                 figsize=(3.6 * len(sweep.controllers) + 1, 3.8), squeeze=False)
        for ax, c in zip(axes[0], sweep.controllers):
            grid = np.full((len(ys), len(xs)), np.nan)
            for r in rows:
                if r["controller"] == c:
                    grid[ys.index(_known_number(r[ky])), xs.index(_known_number(r[kx]))] = value(r)
            image = ax.imshow(np.log10(grid), origin="lower", aspect="auto", cmap="viridis")
            ax.set_xticks(range(len(xs)), [f"{x:g}" for x in xs], rotation=45, fontsize=7)
            ax.set_yticks(range(len(ys)), [f"{y:g}" for y in ys], fontsize=7)
            ax.set(xlabel=kx, ylabel=ky, title=labels[c])
            fig.colorbar(image, ax=ax, label=f"log10 {metric}")
        fig.tight_layout()
        files.save_figure(fig, out / "sweep_heatmap.png", dpi=110)
        plt.close(fig)
        written.append("sweep_heatmap.png")
    return written


def _number(text: Any) -> float | None:
    """A cell as a number: a vector (JSON text) gives its Euclidean norm."""
    value: float | None
    try:
        value = float(text)
    except (TypeError, ValueError):
        try:
            vector = json.loads(text)
            value = float(np.linalg.norm(vector)) if isinstance(vector, list) else None
        except (TypeError, ValueError):
            return None
    return value if value is not None and math.isfinite(value) else None


def _known_number(text: Any) -> float:
    """``_number`` of a cell known to hold one (a grid key's: ``write_plots`` keeps those)."""
    return cast(float, _number(text))
