"""What ``tune`` writes, rewritten after every command: ``best.yaml`` (``controller`` +
``parameters`` of the best feasible COMPLETE trial, the format ``--controller C --parameters
best.yaml`` reads; none when no trial is feasible, with a note), ``trials.csv``,
``optimization_history.png`` (drawn here, the infeasible trials marked as such),
``param_importances.png`` (Optuna's fANOVA plot, seeded; needs two COMPLETE trials, else
skipped with a note) and ``tune.json`` (the summary)."""

import csv
import dataclasses
import io
import typing
import warnings
from pathlib import Path
from typing import TYPE_CHECKING

import yaml

from gsp_drake import files
from gsp_drake.errors import one_line
from gsp_drake.scoring.objective import Objective
from gsp_drake.scoring.study import (
    DATABASE,
    Log,
    TunePlan,
    format_parameters,
    is_evaluated,
    study_digest,
)

if TYPE_CHECKING:
    import optuna
    from matplotlib.figure import Figure


@dataclasses.dataclass
class TuneResult:
    """What a tuning left: the folder, trial counts by state, the best feasible trial (or
    None), how many trials ran now and in how long, the files written and the notes."""

    out: Path
    counts: dict[str, int]
    evaluated: int
    best: dict | None
    ran: int
    seconds: float
    written: list[Path]
    notes: list[str]


def trial_rows(study: "optuna.Study", objective: Objective) -> list[dict]:
    """trials.csv's rows: number, state, value, each parameter, each metric, each
    constraint's violation, feasible, failure, seconds (the trial's, from ask to tell) and
    run_seconds (its runs' simulation wall time, summed)."""
    rows = []
    for trial in study.trials:
        attrs = trial.user_attrs
        metrics = attrs.get("metrics", {})
        row = {"number": trial.number, "state": trial.state.name,
               "value": "" if trial.value is None else trial.value}
        row.update({f"param.{k}": trial.params.get(k, "") for k in objective.parameters})
        row.update({m: "" if metrics.get(m) is None else metrics[m]
                    for m in objective.metrics})
        violations = attrs.get("violations", {})
        row.update({f"violation.{c.key}": violations.get(c.key, "")
                    for c in objective.constraints})
        row["feasible"] = attrs.get("feasible", "") if trial.state.name == "COMPLETE" else ""
        row["failure"] = attrs.get("failure", "interrupted" if trial.state.name == "FAIL"
                                   else "")
        row["seconds"] = attrs.get("seconds", "")
        row["run_seconds"] = attrs.get("run_seconds", "")
        rows.append(row)
    return rows


def best_trial(study: "optuna.Study") -> "optuna.trial.FrozenTrial | None":
    """The feasible COMPLETE trial of least value (the first of equals), or None."""
    feasible = [t for t in study.trials if t.state.name == "COMPLETE"
                and t.user_attrs.get("feasible")]
    return min(feasible, key=lambda t: (t.value, t.number)) if feasible else None


def write_outputs(study: "optuna.Study", plan: TunePlan, *, ran: int = 0, seconds: float = 0.0,
                  log: Log = print) -> TuneResult:
    """best.yaml, trials.csv, the two plots and tune.json in ``plan.out``."""
    objective, out = plan.objective, plan.out
    written, notes = [], []
    rows = trial_rows(study, objective)
    buffer = io.StringIO()
    header = ["number", "state", "value", *(f"param.{k}" for k in objective.parameters),
              *objective.metrics, *(f"violation.{c.key}" for c in objective.constraints),
              "feasible", "failure", "seconds", "run_seconds"]
    writer = csv.DictWriter(buffer, fieldnames=header, lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    files.write_text(out / "trials.csv", buffer.getvalue())
    written.append(out / "trials.csv")
    best = best_trial(study)
    counts: dict[str, int] = {}
    for trial in study.trials:
        counts[trial.state.name] = counts.get(trial.state.name, 0) + 1
    best_summary = None
    if best is None:
        complete = counts.get("COMPLETE", 0)
        note = (f"no feasible trial among {complete} complete one(s)"
                + (f" ({', '.join(c.label for c in objective.constraints)} never held)"
                   if objective.constraints and complete else "")
                + ": best.yaml not written")
        notes.append(note)
        if (out / "best.yaml").exists():
            (out / "best.yaml").unlink()
    else:
        parameters = {k: (int(v) if objective.parameters[k].integer else float(v))
                      for k, v in best.params.items()}
        header_line = (f"# gsp-drake tune: trial {best.number} of {out / DATABASE}, value "
                       f"{best.value:.6g}\n")
        files.write_text(out / "best.yaml", header_line + yaml.safe_dump(
            {"controller": objective.controller, "parameters": parameters}, sort_keys=False))
        written.append(out / "best.yaml")
        best_summary = {"number": best.number, "value": best.value, "parameters": parameters,
                        "metrics": best.user_attrs.get("metrics", {}),
                        "violations": best.user_attrs.get("violations", {})}
    written += _plots(study, objective, out, notes)
    evaluated = sum(is_evaluated(t) for t in study.trials)
    summary = {"controller": objective.controller,
               "objective": str(objective.path) if objective.path else None,
               "objective_resolved": objective.resolved(),
               "sha256": study_digest(plan.identity), "parts": objective.parts,
               "trials_requested": plan.trials, "trials_evaluated": evaluated,
               "states": counts, "ran_now": ran, "seconds_now": round(seconds, 3),
               "trials_per_minute_now": round(60 * ran / seconds, 2) if ran and seconds
               else None,
               "best": best_summary, "notes": notes, "database": str(out / DATABASE)}
    files.write_json(out / "tune.json", summary)
    written.append(out / "tune.json")
    for note in notes:
        log(f"note: {note}")
    return TuneResult(out, counts, evaluated, best_summary, ran, seconds, written, notes)


def _plots(study: "optuna.Study", objective: Objective, out: Path,
           notes: list[str]) -> list[Path]:
    """The optimisation history and the parameter importances, where the study has enough
    trials (else a note); an older command's plot not made now is removed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import optuna
    from optuna.visualization import matplotlib as plots

    written: list[Path] = []
    complete = [t for t in study.trials if t.state.name == "COMPLETE"]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        if complete:
            figure = history_figure(study, controller=objective.controller,
                                    target=_target_name(objective))
            files.save_figure(figure, out / "optimization_history.png", dpi=110)
            plt.close(figure)
            written.append(out / "optimization_history.png")
        else:
            notes.append("no complete trial: optimization_history.png not written")
        if len(complete) >= 2:
            evaluator = optuna.importance.FanovaImportanceEvaluator(seed=objective.seed)
            try:
                ax = plots.plot_param_importances(study, evaluator=evaluator)
                ax.set_title(f"Parameter importances (fANOVA): {objective.controller}")
            except (ValueError, RuntimeError, ZeroDivisionError) as error:
                notes.append(f"parameter importances not computed ({type(error).__name__}: "
                             f"{one_line(error)}): param_importances.png not written")
            else:
                figure = typing.cast("Figure", ax.figure)
                figure.set_size_inches(7, 1.5 + 0.5 * len(objective.parameters))
                figure.tight_layout()
                files.save_figure(figure, out / "param_importances.png", dpi=110)
                plt.close(figure)
                written.append(out / "param_importances.png")
        else:
            notes.append(f"parameter importances need 2 complete trials, the study has "
                         f"{len(complete)}: param_importances.png not written")
    for name in ("optimization_history.png", "param_importances.png"):
        if out / name not in written and (out / name).exists():
            (out / name).unlink()  # an older command's: not this study's state
    return written


def history_figure(study: "optuna.Study", *, controller: str, target: str) -> "Figure":
    """optimization_history.png's figure: each COMPLETE trial's objective value against its
    number, the feasible ones as dots and the infeasible ones as grey crosses (each with its
    legend entry, when there is one), and the best feasible value so far as a line only when a
    trial is feasible (the title says when none is)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    complete = [t for t in study.trials if t.state.name == "COMPLETE" and t.value is not None]
    feasible = [t for t in complete if t.user_attrs.get("feasible")]
    infeasible = [t for t in complete if not t.user_attrs.get("feasible")]
    figure, ax = plt.subplots(figsize=(8, 4.5))
    if feasible:
        ax.plot([t.number for t in feasible], [typing.cast(float, t.value) for t in feasible], "o",
                color="tab:blue", label="feasible trial")
    if infeasible:
        ax.plot([t.number for t in infeasible],
                [typing.cast(float, t.value) for t in infeasible], "x",
                color="0.45", label="infeasible")
    if feasible:
        numbers = [t.number for t in complete]
        best, line = float("inf"), []
        for trial in complete:
            if trial.user_attrs.get("feasible"):
                best = min(best, typing.cast(float, trial.value))
            line.append(best if best < float("inf") else float("nan"))
        ax.step(numbers, line, where="post", color="tab:red", label="best feasible value")
    if complete and all(t.value is not None and t.value > 0 for t in complete):
        ax.set_yscale("log")
    title = f"Optimisation history: {controller}"
    if complete and not feasible:
        title += f" (no feasible trial among {len(complete)})"
    ax.set(xlabel="trial", ylabel=target, title=title)
    ax.grid(True, which="both", lw=0.3)
    if complete:
        ax.legend(fontsize=8)
    figure.tight_layout()
    return figure


def _target_name(objective: Objective) -> str:
    """The objective as the history plot's axis label."""
    terms = " + ".join(f"{w:g}·{'log10 ' if objective.log else ''}{m}"
                       for m, w in objective.minimize.items())
    return f"objective ({terms})"


def summary_text(result: TuneResult) -> str:
    """The lines ``gsp-drake tune`` ends with."""
    states = ", ".join(f"{n} {s.lower()}" for s, n in sorted(result.counts.items()))
    lines = [f"{result.evaluated} trial(s) in the study ({states}); {result.ran} ran now in "
             f"{result.seconds:.1f} s"
             + (f" ({60 * result.ran / result.seconds:.1f} trials/min)"
                if result.ran and result.seconds else "")]
    if result.best is not None:
        lines.append(f"best: trial {result.best['number']}, value {result.best['value']:.6g}, "
                     f"{format_parameters(result.best['parameters'])}")
    lines.append(f"wrote {', '.join(str(p) for p in result.written)}")
    return "\n".join(lines)
