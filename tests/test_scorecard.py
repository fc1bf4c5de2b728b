"""gsp-drake score: the battery on the sweep engine, the scorecard files, its PD row against a
direct simulation, the shipped reference rows against a rerun and against the metrics' table,
a metric added by one row of that table, and a user's controller from a file outside the
package, simulated, swept, scored and tuned from the command line."""

import csv
import dataclasses
import json
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

import gsp_drake
from gsp_drake.cli import main
from gsp_drake.metrics import METRICS, UNITS, run_metrics
from gsp_drake.paper.names import PAPER_CONTROLLERS
from gsp_drake.scoring import battery, scorecard
from gsp_drake.simulation import build_closed_loop, load_scenario, simulate


@pytest.fixture(scope="module")
def scored(tmp_path_factory):
    out = tmp_path_factory.mktemp("score")
    assert main(["score", "--controller", "pd", "--out", str(out), "--workers", "2"]) == 0
    return out


def test_the_scorecard_files_and_columns(scored):
    rows = scorecard.read_reference(scored / "scorecard.csv")
    assert [r["controller"] for r in rows] == list(PAPER_CONTROLLERS)  # pd scored, 4 refs
    pd = rows[0]
    assert list(pd) == list(battery.COLUMNS)
    assert pd["failed_runs"] == 0 and pd["robustness_share"] == 0.0  # PD: 6-73 mm
    for key in battery.COLUMNS[1:-1]:
        assert pd[key] is not None and np.isfinite(pd[key]), key
    summary = json.loads((scored / "scorecard.json").read_text())
    kinds = {c["controller"]: c["kind"] for c in summary["controllers"]}
    assert kinds["pd"] == "scored" and kinds["linear_smc"] == "reference"
    assert (scored / "scorecard.png").stat().st_size > 20_000
    assert "| pd |" in (scored / "scorecard.md").read_text()
    # 30 distinct runs: Case 3 at mass 1.2 is also a robustness cell and ran once.
    runs = [line for f in (scored / "runs" / "pd").glob("*/results.csv")
            for line in f.read_text().splitlines()[1:]]
    assert len(runs) == 33 and len({line.split(",")[0] for line in runs}) == 30


def test_the_pd_row_is_a_direct_simulation(scored):
    row = scorecard.read_reference(scored / "scorecard.csv")[0]
    metrics, _ = run_metrics(simulate(build_closed_loop(load_scenario("complex_trajectory"),
                                                        "pd")))
    assert row["case2_error_m"] == pytest.approx(np.mean(metrics["average_tracking_error_m"]),
                                                 rel=1e-12)
    assert row["case2_effort_N2s"] == pytest.approx(np.mean(metrics["control_effort_N2s"]),
                                                    rel=1e-12)


def test_the_shipped_reference_is_what_the_battery_gives():
    """The reference rows are made by scripts/make_score_reference.py; LSM's Case 2 row
    rerun here (and PD's, scored above, equals its reference row too)."""
    reference = {r["controller"]: r for r in scorecard.read_reference()}
    assert list(reference) == list(PAPER_CONTROLLERS)
    metrics, _ = run_metrics(simulate(build_closed_loop(load_scenario("complex_trajectory"),
                                                        "linear_smc")))
    row = reference["linear_smc"]
    assert row["case2_error_m"] == pytest.approx(np.mean(metrics["average_tracking_error_m"]),
                                                 rel=1e-9)
    assert row["case2_force_tv_N"] == pytest.approx(np.mean(metrics["force_total_variation_N"]),
                                                    rel=1e-9)


def test_scored_pd_equals_its_reference_row(scored):
    now = scorecard.read_reference(scored / "scorecard.csv")[0]
    shipped = scorecard.read_reference()[0]
    for key in battery.COLUMNS[1:]:
        if key == "case2_convergence_steps" or shipped[key] is None:
            assert now[key] == shipped[key]
        else:
            assert now[key] == pytest.approx(shipped[key], rel=1e-9), key


@pytest.mark.parametrize("argv, message", [
    (["--controller", "mpc"], "unknown controller 'mpc'"),
    (["--controller", "pd", "--controller", "pd"], "a controller is named twice"),
    (["--controller", "pd", "--parameters", "{params}"], "is for controller 'linear_smc', "
                                                         "not 'pd'"),
    (["--controller", "pd", "--scheduler", "nonsense"], "not a scheduler address"),
])
def test_bad_score_commands_are_refused_in_one_line(tmp_path, capsys, argv, message):
    params = tmp_path / "best.yaml"
    params.write_text("controller: linear_smc\nparameters: {k1: 200.0}\n")
    argv = [a.format(params=params) for a in argv]
    assert main(["score", *argv, "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and message in err
    assert not (tmp_path / "out").exists()


USER_CONTROLLER = '''
import dataclasses

from gsp_drake import LegController
from gsp_drake.control import ControllerParameters


@dataclasses.dataclass
class GravityPdParameters(ControllerParameters):
    kp: float = 2000.0
    kd: float = 40.0

    def validate(self):
        if self.kp < 0 or self.kd < 0:
            raise ValueError(f"kp and kd must be >= 0, got {self.kp}, {self.kd}")


class GravityPd(LegController):
    """PD with the model's gravity term (a user's controller, outside the package)."""

    parameters_type = GravityPdParameters

    def __init__(self, parameters=None):
        super().__init__(parameters or GravityPdParameters())

    def forces(self, context, e1, e2):
        kp, kd = self.parameter_vector(context)
        return self.dynamics(context).C - kp * e1 - kd * e2
'''


def test_a_user_controller_from_a_file_is_simulated_swept_scored_and_tuned(tmp_path):
    (tmp_path / "mycontrol.py").write_text(textwrap.dedent(USER_CONTROLLER))
    env = {**os.environ, "PYTHONPATH": f"{tmp_path}{os.pathsep}"
           f"{os.environ.get('PYTHONPATH', '')}", "MPLBACKEND": "Agg"}
    script = Path(sys.executable).with_name("gsp-drake")
    ref = "mycontrol:GravityPd"

    def run(*argv):
        done = subprocess.run([str(script), *argv], capture_output=True, text=True,
                              cwd=tmp_path, env=env, timeout=600)
        assert done.returncode == 0, done.stderr[-2000:]
        return done

    run("simulate", "--scenario", "complex_trajectory", "--controller", ref, "--out", "sim")
    metrics = json.loads((tmp_path / "sim" / "complex_trajectory_mycontrol-GravityPd.json")
                         .read_text())
    assert metrics["status"] == "ok" and np.mean(metrics["average_tracking_error_m"]) < 2e-3
    (tmp_path / "spec.yaml").write_text(f"scenario: vertical_lift\nduration: 0.2\n"
                                        f"controllers: [pd, '{ref}']\n"
                                        "grid:\n  controller.kp: [1000.0, 3000.0]\n")
    run("sweep", "spec.yaml", "--out", "swept", "--workers", "2")
    rows = (tmp_path / "swept" / "results.csv").read_text().splitlines()
    assert len(rows) == 1 + 4 and sum(ref in r for r in rows) == 2
    run("score", "--controller", ref, "--out", "scored", "--workers", "2")
    card = scorecard.read_reference(tmp_path / "scored" / "scorecard.csv")
    assert card[0]["controller"] == ref and card[0]["failed_runs"] == 0
    assert [r["controller"] for r in card[1:]] == list(PAPER_CONTROLLERS)
    (tmp_path / "objective.yaml").write_text(
        "parameters:\n  kp: {low: 500.0, high: 8000.0, log: true}\n"
        "minimize: {case2_error_m: 1.0}\nseed: 3\nstartup_trials: 2\n")
    run("tune", "--controller", ref, "--objective", "objective.yaml", "--trials", "3",
        "--out", "tuned", "--workers", "1")
    best = tmp_path / "tuned" / "best.yaml"
    assert best.exists() and "mycontrol:GravityPd" in best.read_text()
    run("simulate", "--scenario", "complex_trajectory", "--controller", ref, "--parameters",
        str(best), "--out", "best")


# ------------------------------------------------------------------ the metrics' one table
def test_the_shipped_reference_csv_is_the_metrics_table():
    """Its header is ``controller`` then the table's metrics, in order (none unknown, none
    missing); each name ends as its unit says; each value is one of its metric's."""
    with open(scorecard.REFERENCE, newline="") as handle:
        header, *lines = list(csv.reader(handle))
    assert header == ["controller", *(m.name for m in METRICS)]
    assert list(battery.COLUMNS) == header
    for metric in METRICS:
        assert metric.name.endswith(UNITS[metric.unit]), metric
    rows = scorecard.read_reference()  # checks every value against its metric
    assert len(rows) == len(lines) == len(PAPER_CONTROLLERS)
    for row in rows:
        for metric in METRICS:
            value = row[metric.name]
            assert metric.problem(value) is None
            if metric.unit == "share":
                assert 0.0 <= value <= 1.0
            if metric.kind == "failed":
                assert value == 0.0  # the paper's five ran every run
            elif metric.unit in ("m", "N", "N² s", "steps"):
                assert value > 0.0, (row["controller"], metric.name)


@pytest.mark.parametrize("change, message", [
    (lambda h, r: (h + ["case9_error_m"], r + ["1e-3"]), "not a scorecard"),
    (lambda h, r: (h[:-1], r[:-1]), "not a scorecard"),
    (lambda h, r: ([h[0], h[2], h[1], *h[3:]], r), "not a scorecard"),
    (lambda h, r: (h, r[:8] + ["1.5"] + r[9:]), "robustness_share = 1.5 is not a share"),
    (lambda h, r: (h, r[:1] + ["-1e-3"] + r[2:]), "case2_error_m = -0.001 is negative"),
    (lambda h, r: (h, r[:-1] + ["0.5"]), "failed_runs = 0.5 is not a whole count"),
])
def test_a_scorecard_csv_off_the_table_is_refused_in_one_line(tmp_path, change, message):
    with open(scorecard.REFERENCE, newline="") as handle:
        header, row, *_ = list(csv.reader(handle))
    header, row = change(header, row)
    path = tmp_path / "scorecard.csv"
    with open(path, "w", newline="") as handle:
        csv.writer(handle).writerows([header, row])
    with pytest.raises(ValueError, match=message) as error:
        scorecard.read_reference(path)
    assert "\n" not in str(error.value)


def test_every_metric_reads_one_cell_of_a_battery_part():
    for metric in METRICS:
        battery.check_metric(metric)
        if metric.kind == "run":
            grid = battery.PARTS[metric.part][1]
            assert len(grid) == len(metric.where) or battery.cells(metric.part) == 1
    step = dataclasses.replace(METRICS_BY_PART["case3"], where=())
    with pytest.raises(ValueError, match="'case3_step50_error_m': where must name part "
                                         "'case3''s grid values"):
        battery.check_metric(step)
    with pytest.raises(ValueError, match="disturbance.step_force = .* is not in part"):
        battery.check_metric(dataclasses.replace(
            step, where=(("disturbance.step_force", (0.0, 0.0, 75.0)),)))
    with pytest.raises(ValueError, match="part 'case4' is not a battery part"):
        battery.check_metric(dataclasses.replace(step, part="case4"))


METRICS_BY_PART = {m.part: m for m in reversed(METRICS)}  # each part's first metric


def _ok(**values):
    return {"status": "ok", "message": "", **values}


def test_score_rows_computes_each_kind_of_the_table():
    """run: the cell at ``where``; share: of every cell (None if one is missing; 0.0 counts
    as not below, as always); failed: across the battery, a failed run's metric absent."""
    cells = battery.cells("robustness")
    assert cells == 24
    step = lambda n: json.dumps([0.0, 0.0, n])  # noqa: E731
    rows = {
        "case2": [_ok(average_tracking_error_m="2e-5", convergence_time_steps="50.5",
                      control_effort_N2s="100", force_total_variation_N="1e4")],
        "case3": [_ok(**{"disturbance.step_force": step(n), "average_tracking_error_m": e})
                  for n, e in ((150.0, "1.5e-4"), (50.0, "5e-5"))]
        + [{"status": "diverged", "message": "at 0.1 s",
            "disturbance.step_force": step(100.0)}],
        "robustness": [_ok(average_tracking_error_m=str(e)) for e in [5e-4] * 17 + [0.0]]
        + [_ok(average_tracking_error_m="2e-3")] * 6,
        "noise": [_ok(**{"faults.sensor_noise_std": "0.001",
                         "average_tracking_error_m": "0.25"})],
    }
    card = battery.score_rows("pd", rows)
    row = card.row
    assert list(row) == list(battery.COLUMNS)
    assert row["case2_error_m"] == 2e-5 and row["case2_convergence_steps"] == 50.5
    assert row["case3_step50_error_m"] == 5e-5 and row["case3_step150_error_m"] == 1.5e-4
    assert row["case3_step100_error_m"] is None  # diverged: absent, never made up
    assert row["robustness_share"] == 17 / 24
    assert row["noise_1e-3_error_m"] == 0.25 and row["noise_1e-4_error_m"] is None
    assert row["quantization_1e-5_error_m"] is None  # a part left out
    assert row["failed_runs"] == 1 and isinstance(row["failed_runs"], int)
    assert card.failures == [{"part": "case3", "status": "diverged", "message": "at 0.1 s",
                              "disturbance.step_force": step(100.0)}]
    assert battery.meets_goals(row) == {"case2_error_m": True, "case2_effort_N2s": True,
                                        "case2_force_tv_N": True,
                                        "case3_step100_error_m": False}
    rows["robustness"] = rows["robustness"][:-1]
    assert battery.score_rows("pd", rows).row["robustness_share"] is None


NEW_METRIC = ('    ScorecardMetric("case2_peak_error_m", "m", "case2",\n'
              '                    source="peak_tracking_error_final_1s_m"),\n')


def test_a_new_metric_is_one_row_of_the_table(tmp_path):
    """A copy of the package with one row added to ``metrics.METRICS`` (and nothing else):
    the battery scores it, the scorecard writes it, ``tune`` may use it (and runs its part),
    and the shipped reference CSV, made before it, is refused until it is made again."""
    package = Path(gsp_drake.__file__).parent
    copy = tmp_path / "gsp_drake"
    shutil.copytree(package, copy, ignore=shutil.ignore_patterns("__pycache__"))
    source = (copy / "metrics.py").read_text()
    anchor = '    ScorecardMetric("failed_runs"'
    assert source.count(anchor) == 1
    (copy / "metrics.py").write_text(source.replace(anchor, NEW_METRIC + anchor))
    check = textwrap.dedent("""
        from pathlib import Path
        import gsp_drake
        from gsp_drake.scoring import battery, scorecard
        from gsp_drake.scoring.objective import objective_from_data
        assert Path(gsp_drake.__file__).parent == Path(COPY), gsp_drake.__file__
        assert battery.COLUMNS[-2:] == ("case2_peak_error_m", "failed_runs")
        from gsp_drake.metrics import METRICS
        row = {"status": "ok", "message": "",
               **{m.source: "1e-3" for m in METRICS if m.part == "case2"},
               "peak_tracking_error_final_1s_m": "3e-4"}
        card = battery.score_rows("pd", {"case2": [row]})
        assert card.row["case2_peak_error_m"] == 3e-4, card.row
        assert scorecard.csv_text([card.row]).splitlines()[0].split(",")[-2] == \\
            "case2_peak_error_m"
        spec = {"parameters": {"kp": {"low": 500.0, "high": 900.0}},
                "minimize": {"case2_peak_error_m": 1.0}}
        assert objective_from_data(spec, "pd").parts == ["case2"]
        try:
            scorecard.read_reference()
        except ValueError as error:
            assert "not a scorecard" in str(error)
        else:
            raise AssertionError("the old reference CSV was taken")
        print("one row: ok")
    """).replace("COPY", repr(str(copy)))
    env = {**os.environ, "PYTHONPATH": str(tmp_path), "MPLBACKEND": "Agg"}
    done = subprocess.run([sys.executable, "-c", check], capture_output=True, text=True,
                          env=env, cwd=tmp_path, timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    assert "one row: ok" in done.stdout

