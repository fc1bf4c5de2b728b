"""gsp-drake score: the battery on the sweep engine, the scorecard files, its PD row against a
direct simulation, the shipped reference rows against a rerun, and a user's controller from a
file outside the package, simulated, swept, scored and tuned from the command line."""

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from gsp_drake.cli import main
from gsp_drake.metrics import run_metrics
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
