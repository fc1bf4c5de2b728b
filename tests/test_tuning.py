"""gsp-drake tune: PD's kp and kd tuned on the battery's Case 2 (real runs on one shared Dask
worker), the same trials from the same seed, a resumed study, bad objectives refused by name
before any trial, diverged runs pruned, an infeasible constraint, another study in the same
folder refused."""

import csv
import json
import re

import numpy as np
import optuna
import pytest
import yaml

from gsp_drake.cli import build_parser, main
from gsp_drake.control.registry import read_parameters_file
from gsp_drake.metrics import METRICS
from gsp_drake.scoring import tuning
from gsp_drake.scoring.battery import PARTS
from gsp_drake.scoring.objective import Constraint, ParameterRange, objective_from_data
from gsp_drake.scoring.study import STUDY_NAME, check_inputs, part_sweeps
from gsp_drake.sweeps.sweep import execute

PD = {"parameters": {"kp": {"low": 500.0, "high": 20000.0, "log": True},
                     "kd": {"low": 5.0, "high": 300.0, "log": True}},
      "minimize": {"case2_error_m": 1.0}, "seed": 1, "startup_trials": 3}
TRIALS = 6


def _quiet(*_):
    pass


def _spec(folder, data, name="objective.yaml"):
    path = folder / name
    path.write_text(yaml.safe_dump(data))
    return path


def _rows(path):
    with open(path, newline="") as handle:
        return list(csv.DictReader(handle))


@pytest.fixture(scope="module")
def client(dask_client):
    return dask_client


@pytest.fixture(scope="module")
def tuned(tmp_path_factory, client):
    folder = tmp_path_factory.mktemp("tune")
    spec = _spec(folder, PD)
    result = tuning.tune("pd", spec, folder / "out", trials=TRIALS, log=_quiet, client=client)
    return folder, spec, result


def test_tuning_pd_lowers_the_case2_error_below_the_defaults(tuned, client, tmp_path):
    folder, _, result = tuned
    (sweep,) = part_sweeps("pd", ["case2"]).values()
    (task,) = sweep.tasks()
    default = client.submit(execute, task, scenario_text=sweep.scenario_text,
                            pure=False).result()
    assert default["status"] == "ok"
    assert default["average_tracking_error_m"] == pytest.approx(5.98e-3, rel=0.01)
    assert result.evaluated == TRIALS and result.counts == {"COMPLETE": TRIALS}
    best = result.best
    assert best["metrics"]["case2_error_m"] < 0.5 * default["average_tracking_error_m"]
    rows = _rows(folder / "out" / "trials.csv")
    assert [int(r["number"]) for r in rows] == list(range(TRIALS))
    assert float(rows[best["number"]]["case2_error_m"]) == best["metrics"]["case2_error_m"]
    assert best["value"] == min(float(r["value"]) for r in rows)
    for name in ("optimization_history.png", "param_importances.png"):
        assert (folder / "out" / name).stat().st_size > 10_000
    summary = json.loads((folder / "out" / "tune.json").read_text())
    assert summary["best"]["number"] == best["number"] and summary["parts"] == ["case2"]
    # best.yaml: what --controller pd --parameters reads, and the same run again.
    path = folder / "out" / "best.yaml"
    assert read_parameters_file(path, "pd") == ("pd", best["parameters"])
    out = tmp_path / "sim"
    assert main(["simulate", "--scenario", "complex_trajectory", "--controller", "pd",
                 "--parameters", str(path), "--out", str(out)]) == 0
    metrics = json.loads((out / "complex_trajectory_pd.json").read_text())
    assert np.mean(metrics["average_tracking_error_m"]) == pytest.approx(
        best["metrics"]["case2_error_m"], rel=1e-9)


def test_one_worker_and_one_seed_give_the_same_trials_twice(tuned, client, tmp_path):
    folder, spec, _ = tuned
    again = 4  # startup_trials 3: the fourth is TPE's own
    tuning.tune("pd", spec, tmp_path / "again", trials=again, log=_quiet, client=client)
    first = _rows(folder / "out" / "trials.csv")[:again]
    second = _rows(tmp_path / "again" / "trials.csv")
    timing = ("seconds", "run_seconds")
    assert [{k: v for k, v in r.items() if k not in timing} for r in second] == \
        [{k: v for k, v in r.items() if k not in timing} for r in first]
    assert len({r["param.kp"] for r in second}) == again  # not one point four times


def test_the_same_command_resumes(client, tmp_path):
    spec = _spec(tmp_path, PD)
    out = tmp_path / "out"
    first = tuning.tune("pd", spec, out, trials=2, log=_quiet, client=client)
    assert first.ran == 2
    # A process killed mid-trial leaves it RUNNING: marked failed, not counted, on resume.
    study = optuna.load_study(study_name=STUDY_NAME,
                              storage=f"sqlite:///{out / 'tune.db'}")
    study.ask()
    lines = []
    second = tuning.tune("pd", spec, out, trials=4, log=lines.append, client=client)
    assert second.ran == 2 and second.evaluated == 4
    assert second.counts == {"COMPLETE": 4, "FAIL": 1}
    assert any("1 interrupted trial(s)" in line for line in lines)
    rows = _rows(out / "trials.csv")
    assert [r["state"] for r in rows] == ["COMPLETE"] * 2 + ["FAIL"] + ["COMPLETE"] * 2
    assert rows[2]["failure"] == "interrupted"
    assert len({r["param.kp"] for r in rows}) == 5  # the resumed sampler draws anew
    third = tuning.tune("pd", spec, out, trials=4, log=_quiet, client=client)
    assert third.ran == 0 and third.evaluated == 4


BAD = [
    ("unknown metric", {"minimize": {"case2_eror_m": 1.0}}, "unknown metric 'case2_eror_m'"),
    ("empty range", {"parameters": {"kp": {"low": 500.0, "high": 500.0}}},
     "parameters.kp: empty range"),
    ("min > max", {"parameters": {"kp": {"low": 900.0, "high": 100.0}}},
     "parameters.kp: min > max"),
    ("constraint min > max",
     {"constraints": {"case2_error_m": {"min": 1e-3, "max": 1e-4}}},
     "constraints.case2_error_m: min > max"),
    ("unknown parameter", {"parameters": {"kq": {"low": 1.0, "high": 2.0}}},
     "no numeric parameter 'kq'"),
    ("log of zero", {"parameters": {"kd": {"low": 0.0, "high": 2.0, "log": True}}},
     "parameters.kd: a log range needs low > 0"),
    ("invalid bound", {"parameters": {"kd": {"low": -1.0, "high": 2.0}}},
     "parameters.kd: controller 'pd': kd must be finite and >= 0"),
    ("unknown field", {"trails": 3}, "unknown field 'trails'"),
    ("no parameters", {"parameters": {}}, "parameters: none given"),
    ("unknown range field", {"parameters": {"kp": {"low": 1.0, "high": 2.0, "steps": 1}}},
     "parameters.kp: unknown field 'steps'"),
    ("non-tunable metric", {"minimize": {"failed_runs": 1.0}},
     "minimize: metric 'failed_runs' cannot be tuned on (tunable metrics: case2_error_m"),
    ("non-tunable constraint", {"constraints": {"failed_runs": {"max": 0}}},
     "constraints: metric 'failed_runs' cannot be tuned on"),
    ("unknown constraint metric", {"constraints": {"case9_error_m": {"max": 1.0}}},
     "constraints: unknown metric 'case9_error_m' (metrics: case2_error_m"),
]


@pytest.mark.parametrize(("case", "change", "named"), BAD, ids=[b[0] for b in BAD])
def test_a_bad_objective_is_refused_by_name_before_any_trial(tmp_path, case, change, named):
    spec = _spec(tmp_path, {**PD, **change})
    with pytest.raises(ValueError, match="objective spec .*" + re.escape(named)) as error:
        check_inputs(controller="pd", objective=spec, trials=3, out=tmp_path / "out")
    assert "\n" not in str(error.value)
    assert not (tmp_path / "out" / "tune.db").exists()


@pytest.mark.parametrize("metric", [m for m in METRICS if m.tunable], ids=lambda m: m.name)
def test_every_tunable_metric_of_the_table_names_the_battery_part_a_trial_runs(metric):
    """The metrics' table is what ``tune`` reads: each tunable metric is accepted, in the
    objective and as a constraint, and its trial runs its part (no parallel list to forget)."""
    spec = {**PD, "minimize": {metric.name: 1.0}}
    assert objective_from_data(spec, "pd").parts == [metric.part]
    spec = {**PD, "constraints": {metric.name: {"max": 1.0}}}
    assert objective_from_data(spec, "pd").parts == sorted(
        {"case2", metric.part}, key=list(PARTS).index)
    assert not [m for m in METRICS if m.kind == "failed" and m.tunable]


def test_parameters_valid_only_together_are_accepted_and_sampled_on_their_grid(tmp_path):
    # finite_time_smc: m, n odd with 1 < m/n < 2; m = 7 is valid with n = 5, not with n's
    # default 3; m = 11 with no n of the range.
    spec = {"parameters": {"m": {"low": 5, "high": 7, "step": 2},
                           "n": {"low": 3, "high": 5, "step": 2}},
            "minimize": {"case3_step100_error_m": 1.0}, "log": True,
            "constraints": {"case2_error_m": {"max": "4e-5"}}}  # PyYAML's 4e-5 is a text
    objective = objective_from_data(spec, "finite_time_smc")
    assert objective.parameters["m"] == ParameterRange(5, 7, False, True, 2)
    assert objective.parts == ["case2", "case3"]
    assert objective.constraints == (Constraint("case2_error_m", "max", 4e-5),)
    spec["parameters"]["m"]["high"] = 11
    with pytest.raises(ValueError, match=r"parameters.m: controller 'finite_time_smc': m/n "
                                         r"must lie in \(1, 2\), got 11/3"):
        objective_from_data(spec, "finite_time_smc")


def _has_tune_command():
    return "tune" in build_parser()._subparsers._group_actions[0].choices


@pytest.mark.skipif(not _has_tune_command(), reason="cli.py has no tune command yet")
@pytest.mark.parametrize(("case", "change", "named"), BAD[:5], ids=[b[0] for b in BAD[:5]])
def test_the_cli_refuses_a_bad_objective_in_one_line(tmp_path, capsys, case, change, named):
    spec = _spec(tmp_path, {**PD, **change})
    out = tmp_path / "out"
    assert main(["tune", "--controller", "pd", "--objective", str(spec), "--trials", "3",
                 "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("gsp-drake: error: objective spec") and "\n" not in err
    assert named in err
    assert not (out / "tune.db").exists()


def test_a_diverged_run_prunes_its_trial_naming_it(client, tmp_path):
    spec = _spec(tmp_path, {"parameters": {"kp": {"low": 1e8, "high": 1e9, "log": True}},
                            "minimize": {"case2_error_m": 1.0}})
    lines = []
    result = tuning.tune("pd", spec, tmp_path / "out", trials=1, log=lines.append,
                         client=client)
    assert result.counts == {"PRUNED": 1} and result.evaluated == 1 and result.best is None
    (row,) = _rows(tmp_path / "out" / "trials.csv")
    assert row["state"] == "PRUNED" and row["value"] == "" and row["case2_error_m"] == ""
    assert "case2: diverged" in row["failure"]
    assert not (tmp_path / "out" / "best.yaml").exists()
    assert any(line.startswith("note: no feasible trial") for line in lines)


def test_an_infeasible_constraint_writes_no_best_and_says_so(client, tmp_path):
    data = {**PD, "minimize": {"case2_effort_N2s": 1.0},
            "constraints": {"case2_error_m": {"max": 1e-9}}}
    spec = _spec(tmp_path, data)
    out = tmp_path / "out"
    lines = []
    result = tuning.tune("pd", spec, out, trials=2, log=lines.append, client=client)
    assert result.counts == {"COMPLETE": 2} and result.best is None
    notes = [line for line in lines if line.startswith("note: no feasible trial")]
    assert len(notes) == 1 and "case2_error_m <= 1e-09 never held" in notes[0]
    assert not (out / "best.yaml").exists()
    assert json.loads((out / "tune.json").read_text())["best"] is None
    for row in _rows(out / "trials.csv"):
        assert row["feasible"] == "False"
        violation = float(row["violation.case2_error_m.max"])
        assert violation == pytest.approx(float(row["case2_error_m"]) / 1e-9 - 1)
        assert violation > 0
    # Another objective in the same folder: refused naming what differs, nothing run ...
    loose = _spec(tmp_path, {**data, "constraints": {"case2_error_m": {"max": 1.0}}},
                  "loose.yaml")
    with pytest.raises(ValueError, match="holds another tuning study: objective.constraints "
                                         "differs.*`new`"):
        tuning.tune("pd", loose, out, trials=3, log=_quiet, client=client)
    assert len(_rows(out / "trials.csv")) == 2
    # ... unless --new, which keeps the old study aside.
    fresh = tuning.tune("pd", loose, out, trials=1, new=True, log=_quiet, client=client)
    assert fresh.evaluated == 1 and fresh.best is not None
    (kept,) = out.glob("previous-*")
    assert (kept / "tune.db").exists() and (kept / "trials.csv").exists()
    assert read_parameters_file(out / "best.yaml")[0] == "pd"


def _history_study(feasible_values, infeasible_values):
    """An in-memory study of COMPLETE trials (the feasible first, then the infeasible)."""
    study = optuna.create_study()
    distribution = optuna.distributions.FloatDistribution(1.0, 10.0)
    for value, feasible in [*((v, True) for v in feasible_values),
                            *((v, False) for v in infeasible_values)]:
        study.add_trial(optuna.trial.create_trial(
            params={"kp": 2.0}, distributions={"kp": distribution}, value=value,
            user_attrs={"feasible": feasible}))
    return study


def _drawn(figure):
    (ax,) = figure.axes
    legend = ax.get_legend()
    texts = [t.get_text() for t in legend.get_texts()] if legend else []
    lines = {line.get_label(): line for line in ax.get_lines()}
    return ax, texts, lines


@pytest.mark.parametrize("kind", ["all infeasible", "mixed"])
def test_the_history_plot_marks_infeasible_trials_and_draws_the_best_only_if_feasible(kind):
    import matplotlib.pyplot as plt

    from gsp_drake.scoring.outputs import history_figure

    feasible = [] if kind == "all infeasible" else [3.0, 2.0]
    study = _history_study(feasible, [5.0, 1.0, 4.0])
    figure = history_figure(study, controller="pd", target="objective (1·case2_error_m)")
    ax, texts, lines = _drawn(figure)
    assert "infeasible" in texts
    crosses = lines["infeasible"]
    assert crosses.get_marker() == "x" and crosses.get_linestyle() == "None"
    assert list(crosses.get_ydata()) == [5.0, 1.0, 4.0]
    if kind == "all infeasible":
        assert texts == ["infeasible"]  # no "best" line, no feasible dots
        assert "no feasible trial among 3" in ax.get_title()
    else:
        assert texts == ["feasible trial", "infeasible", "best feasible value"]
        dots = lines["feasible trial"]
        assert dots.get_marker() == "o" and dots.get_marker() != crosses.get_marker()
        # The best line is the feasible trials' running minimum: the infeasible 1.0 is not it.
        best = np.asarray(lines["best feasible value"].get_ydata(), dtype=float)
        assert list(best) == [3.0, 2.0, 2.0, 2.0, 2.0]
        assert "no feasible" not in ax.get_title()
    plt.close(figure)
