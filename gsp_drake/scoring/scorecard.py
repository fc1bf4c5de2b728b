"""``gsp-drake score``: a controller on the paper's battery, beside the paper's five.

Writes ``scorecard.md``, ``scorecard.csv``, ``scorecard.json`` and ``scorecard.png``. The paper's
five controllers are reference rows computed by the same battery and shipped in
``gsp_drake/scoring/reference/scorecard_paper.csv`` (made by ``scripts/make_score_reference.py``);
a controller scored now replaces its reference row. Its columns, their units and the goals are
the scorecard metrics' table's (``gsp_drake.metrics.METRICS``). ``score(...)`` is the entry a
notebook calls (and ``gsp-drake score``): the inputs checked, the battery run, the scorecard
written.
"""

import csv
import dataclasses
import io
import math
import os
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from gsp_drake import files
from gsp_drake.control.registry import (
    make_controller,
    read_parameters_file,
    resolve_controller,
)
from gsp_drake.errors import RunFailedError, refusing
from gsp_drake.metrics import METRICS, METRICS_BY_NAME, number
from gsp_drake.scoring.battery import (
    COLUMNS,
    GOALS,
    Scorecard,
    battery_sweeps,
    folder_name,
    meets_goals,
    run_battery,
)
from gsp_drake.sweeps.sweep import DEFAULT_SCHEDULER_TIMEOUT_S, check_address

if TYPE_CHECKING:
    from matplotlib.figure import Figure

REFERENCE = Path(__file__).resolve().parent / "reference" / "scorecard_paper.csv"


def read_reference(path: "str | os.PathLike[str]" = REFERENCE) -> list[dict[str, Any]]:
    """The rows of a scorecard CSV (by default the reference rows: the paper's five through
    the battery), numbers as floats; ValueError unless its columns are the table's
    (``metrics.METRICS``) and each value is one of its metric's (``ScorecardMetric.problem``)."""
    with open(path, newline="") as handle:
        rows = list(csv.DictReader(handle))
    if not rows or list(rows[0]) != list(COLUMNS):
        raise ValueError(f"{path}: not a scorecard (its columns are not {list(COLUMNS)})")
    read: list[dict[str, Any]] = [{k: (v if k == "controller" else number(v))
                                   for k, v in r.items()} for r in rows]
    for row in read:
        for metric in METRICS:
            problem = metric.problem(row[metric.name])
            if problem:
                raise ValueError(f"{path}: row {row['controller']}: {problem}")
    return read


def csv_text(rows: Iterable[Mapping[str, Any]]) -> str:
    """scorecard.csv's text of scorecard rows (``COLUMNS``; a missing value empty)."""
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=COLUMNS, lineterminator="\n")
    writer.writeheader()
    for row in rows:
        writer.writerow({k: "" if row.get(k) is None else row[k] for k in COLUMNS})
    return buffer.getvalue()


def _format(value: float | None) -> str:
    """A scorecard value in the Markdown table (three digits, a missing one as a dash)."""
    if value is None:
        return "–"
    if isinstance(value, float) and not value.is_integer() or abs(value) >= 1e5:
        return f"{value:.3g}"
    return f"{value:g}"


def write_scorecard(cards: Sequence[Scorecard], out: "str | os.PathLike[str]", *,
                    reference: list[dict[str, Any]] | None = None,
                    command: str = "") -> list[Path]:
    """The scorecard files in ``out``: the scored controllers first, then the reference rows
    of the paper's five not scored now. Returns the paths written."""
    out = Path(out)
    reference = read_reference() if reference is None else reference
    scored = {card.controller for card in cards}
    rows = [card.row for card in cards] + [r for r in reference if r["controller"] not in scored]
    kinds = {card.controller: "scored" for card in cards} | {
        r["controller"]: "reference" for r in reference if r["controller"] not in scored}
    written = [out / "scorecard.csv", out / "scorecard.json", out / "scorecard.md",
               out / "scorecard.png"]
    files.write_text(written[0], csv_text(rows))
    files.write_json(written[1], {
        "command": command, "columns": list(COLUMNS), "goals": GOALS,
        "units": {m.name: m.unit for m in METRICS},
        "controllers": [{"controller": r["controller"], "kind": kinds[r["controller"]],
                         "metrics": {k: r.get(k) for k in COLUMNS if k != "controller"},
                         "goals_met": meets_goals(r),
                         "failures": next((c.failures for c in cards
                                           if c.controller == r["controller"]), [])}
                        for r in rows]})
    lines = [f"# Scorecard\n\n`{command}`\n" if command else "# Scorecard\n",
             "| " + " | ".join(COLUMNS) + " | all goals |",
             "|" + "---|" * (len(COLUMNS) + 1)]
    for r in rows:
        met = meets_goals(r)
        mark = "✓" if all(met.values()) else f"{sum(met.values())}/{len(met)}"
        label = r["controller"] + (" (reference)" if kinds[r["controller"]] == "reference"
                                   else "")
        lines.append("| " + " | ".join([label] + [_format(r.get(k)) for k in COLUMNS[1:]])
                     + f" | {mark} |")
    lines.append("")
    lines.append("Goals (all at once): " + ", ".join(f"{k} ≤ {v:g}" for k, v in GOALS.items()))
    for card in cards:
        for failure in card.failures:
            lines.append(f"- {card.controller} failed in {failure['part']}: "
                         f"{failure['status']}: {failure['message']}")
    files.write_text(written[2], "\n".join(lines) + "\n")
    _figure(rows, kinds, written[3])
    return written


# The scorecard figure's words: each metric's panel title (its unit and which way is better
# come from ``metrics.METRICS``; a metric without a title here is titled by its name).
PANEL_TITLES = {
    "case2_error_m": "Case 2: tracking error",
    "case2_convergence_steps": "Case 2: convergence time",
    "case2_effort_N2s": "Case 2: control effort",
    "case2_force_tv_N": "Case 2: force total variation",
    "case3_step50_error_m": "Case 3, 50 N step: error",
    "case3_step100_error_m": "Case 3, 100 N step: error",
    "case3_step150_error_m": "Case 3, 150 N step: error",
    "robustness_share": "Case 3 mass × step grid:\nshare of runs below 1 mm",
    "noise_1e-4_error_m": "sensor noise σ 0.1 mm: error",
    "noise_1e-3_error_m": "sensor noise σ 1 mm: error",
    "quantization_1e-5_error_m": "encoder resolution 10 µm: error",
    "delay_2_error_m": "sensor delay 2 steps: error",
    "saturation_150N_error_m": "forces saturated at 150 N: error",
    "failed_runs": "failed runs of the battery",
}
# A metric's unit (``ScorecardMetric.unit``) in words, for the y axes.
UNIT_WORDS = {"m": "metres (m)", "steps": "control steps (1 ms)",
              "N² s": "force² × time (N² s)", "N": "newtons (N)",
              "share": "share of the runs (0 to 1)", "runs": "runs"}


def _panel(ax: Any, metric: str, rows: Sequence[Mapping[str, Any]], names: Sequence[str],
           colors: Sequence[str], kinds: Mapping[str, str], labels: Sequence[str]) -> None:
    """One metric's bars: its title in words, which way is better, its unit in words."""
    entry = METRICS_BY_NAME[metric]
    values = np.array([np.nan if r.get(metric) is None else r[metric] for r in rows],
                      dtype=float)
    bars = ax.bar(range(len(rows)), np.nan_to_num(values, nan=0.0), color=colors,
                  edgecolor=["black" if kinds[n] == "scored" else "none" for n in names])
    for bar, value in zip(bars, values):
        if not np.isfinite(value):
            ax.annotate("n/a", (bar.get_x() + bar.get_width() / 2, 0), ha="center",
                        va="bottom", fontsize=8)
    finite = values[np.isfinite(values) & (values > 0)]
    if finite.size and finite.max() / finite.min() > 100:
        ax.set_yscale("log")
    better = f"{entry.better} is better"
    if metric in GOALS:
        ax.axhline(GOALS[metric], color="black", ls="--", lw=1)
        better += "; dashed: the goal"
    ax.set_title(f"{PANEL_TITLES.get(metric, metric)}\n({better})", fontsize=10)
    if metric == "failed_runs":  # a count: from 0, whole numbers
        ax.set_ylim(0, max(1.0, np.nanmax(values) * 1.15))
        ax.yaxis.get_major_locator().set_params(integer=True)
    ax.set_ylabel(UNIT_WORDS.get(entry.unit, entry.unit), fontsize=9)
    ax.set_xticks(range(len(rows)), labels, rotation=45, ha="right", fontsize=9)
    ax.tick_params(axis="y", labelsize=9)
    ax.set_axisbelow(True)  # grid lines behind the bars
    ax.grid(True, axis="y", which="both", lw=0.3)


def scorecard_figure(rows: Sequence[Mapping[str, Any]],
                     kinds: Mapping[str, str]) -> "Figure":
    """scorecard.png's figure: a bar chart per metric, one bar per controller (outlined: scored
    now), three panels a row so that its words stay readable at a page's width."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    metrics = [k for k in COLUMNS if k != "controller"]
    columns = 3
    lines = math.ceil(len(metrics) / columns)
    fig, axes = plt.subplots(lines, columns, figsize=(3.4 * columns, 3.3 * lines),
                             squeeze=False)
    names = [r["controller"] for r in rows]
    colors, labels = [], []
    for name in names:
        try:
            entry = resolve_controller(name)
        except ValueError:
            colors.append("grey")
            labels.append(name)
        else:
            colors.append(entry.color)
            labels.append(entry.label)
    for ax, metric in zip(axes.flat, metrics):
        _panel(ax, metric, rows, names, colors, kinds, labels)
    for ax in list(axes.flat)[len(metrics):]:
        ax.set_visible(False)
    references = any(kind == "reference" for kind in kinds.values())
    fig.suptitle("Scorecard: each metric per controller on the paper's battery" +
                 ("\n(outlined: scored now; the others: the shipped reference rows)"
                  if references else ""), fontsize=11)
    fig.tight_layout(rect=(0.0, 0.0, 1.0, 1.0 - 0.45 / fig.get_figheight()))  # the title above
    return fig


def _figure(rows: Sequence[Mapping[str, Any]], kinds: Mapping[str, str], path: Path) -> None:
    """scorecard.png (see ``scorecard_figure``)."""
    import matplotlib.pyplot as plt

    fig = scorecard_figure(rows, kinds)
    files.save_figure(fig, path, dpi=100)
    plt.close(fig)


# ----------------------------------------------------------------------------- the entry
@dataclasses.dataclass
class ScoreResult:
    """A finished ``score``: the scorecards (the scored controllers, in order), scorecard.md's
    text, the files written and the seconds the battery and the files took."""

    cards: list[Scorecard]
    markdown: str
    written: list[Path]
    seconds: float


def score(controllers: str | Sequence[str], *, out: "str | os.PathLike[str]",
          parameter_files: Sequence[str | Path] = (),
          overlay: str | None = None, workers: int | None = None, scheduler: str | None = None,
          scheduler_timeout: float = DEFAULT_SCHEDULER_TIMEOUT_S, html: bool = False,
          command: str = "", log: Callable[[str], None] = print,
          client: Any = None) -> ScoreResult:
    """Scores ``controllers`` on the battery into ``out`` (runs resumed), what ``gsp-drake
    score`` calls: the scorecard files beside the paper's reference rows (none beside a
    battery under ``overlay``), and with ``html`` a Meshcat replay of each in Case 3.

    Args:
        controllers: shipped names, entry points or ``package.module:Class``, each once.
        out: the folder (``runs/`` per controller and part, the scorecard files).
        parameter_files: parameters YAMLs (as ``tune`` writes), each for one scored controller.
        overlay: a YAML mapping written over every battery scenario.
        workers, scheduler, scheduler_timeout, client: the Dask cluster (as ``sweep_study``).
        command: the command line shown in the scorecard (none by default).
        log: where the progress lines go.

    Raises:
        InputError: before any run: a controller unknown or named twice, a parameters file
            not for a scored controller, a battery sweep refused, a bad scheduler address,
            an unwritable folder, or one in use or holding another study.
        SchedulerError: a ``RunFailedError``: the scheduler could not be reached.
    """
    with refusing():
        names, fixed, folder = _check_score(controllers, parameter_files, overlay, scheduler,
                                            out)
    start = time.perf_counter()
    cards = run_battery(names, folder, parameters=fixed, workers=workers,
                        scheduler=scheduler, scheduler_timeout=scheduler_timeout, log=log,
                        client=client, scenario_overlay=overlay)
    # The shipped reference rows are of the standard battery: not beside an overlaid one.
    written = write_scorecard(cards, folder, command=command,
                              reference=[] if overlay else None)
    _raise_controller_failures(cards, folder)
    if html:
        written += _replays(cards, fixed, folder, overlay)
    return ScoreResult(cards, (folder / "scorecard.md").read_text(), written,
                       time.perf_counter() - start)


def _check_score(controllers: str | Sequence[str],
                 parameter_files: Sequence[str | Path], overlay: str | None,
                 scheduler: str | None, out: "str | os.PathLike[str]"
                 ) -> tuple[list[str], dict[str, dict[str, Any]], Path]:
    """(the controllers, their parameters, the folder): every battery sweep checked before
    any run (ValueError); the folder is made last, so a refusal leaves none."""
    given = [controllers] if isinstance(controllers, str) else list(controllers)
    names = list(dict.fromkeys(given))
    if not names:
        raise ValueError("`controllers`: name at least one controller")
    if len(names) != len(given):
        raise ValueError("`controllers`: a controller is named twice")
    parameters: dict[str, dict[str, Any]] = {}
    for path in parameter_files:
        target, values = read_parameters_file(path, names[0] if len(names) == 1 else None)
        if target is None or target not in names:
            raise ValueError(f"parameters file {path}: is for {target!r}, which is not "
                             "scored (`controllers`)")
        parameters[target] = values
    for name in names:  # every battery sweep checked before any run
        battery_sweeps(name, parameters=parameters.get(name), scenario_overlay=overlay)
        # Built once: a controller whose __init__ raises is refused here, not 33 failed runs.
        make_controller(name, **parameters.get(name, {}))
    if scheduler is not None:
        check_address(scheduler)
    return names, parameters, files.writable_folder(out)


def _raise_controller_failures(cards: Sequence[Scorecard], folder: Path) -> None:
    """``RunFailedError`` (one line, after the scorecard is written) if a controller's own
    code failed in a battery run (``ControllerFailure``: it raised, or gave no six finite
    forces): its row then measures its bug, not the controller (a robustness share of 0
    from 33 failed runs looked measured)."""
    for card in cards:
        own = [f for f in card.failures if f["message"].startswith("ControllerFailure: ")]
        if own:
            first = own[0]["message"].removeprefix("ControllerFailure: ")
            raise RunFailedError(
                f"{first} (battery part {own[0]['part']}; its own code failed in {len(own)} "
                f"battery run(s)): {folder / 'scorecard.md'} counts them as failed runs, not "
                "measurements")


def _replays(cards: Sequence[Scorecard], parameters: Mapping[str, Mapping[str, Any]],
             out: Path, overlay: str | None) -> list[Path]:
    """A Meshcat replay of each scored controller in Case 3."""
    from gsp_drake.simulation import replay
    from gsp_drake.simulation.closed_loop import build_closed_loop, simulate
    from gsp_drake.simulation.scenarios import load_scenario

    written = []
    for card in cards:
        loop = build_closed_loop(load_scenario("disturbance_step", overlay=overlay),
                                 make_controller(card.controller,
                                                 **parameters.get(card.controller, {})))
        path = out / f"replay_{folder_name(card.controller)}_case3.html"
        replay.write_replay(simulate(loop), path)
        written.append(path)
    return written
