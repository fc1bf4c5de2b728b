import json
import subprocess
import sys
from pathlib import Path

from gsp_drake.cli import main
from gsp_drake.geometry import GspGeometry
from gsp_drake.model import make_sdf
from gsp_drake.resources import model_file


def test_fk_benchmark_writes_the_study(tmp_path, capsys):
    assert main(["fk-benchmark", "--points", "40", "--scipy-points", "10",
                 "--out", str(tmp_path)]) == 0
    printed = capsys.readouterr().out
    assert "warm_start" in printed and "x scipy" in printed
    study = json.loads((tmp_path / "fk_study.json").read_text())
    assert (tmp_path / "fk_study.png").stat().st_size > 10_000
    assert set(study["initializers"]) == {"svr", "mlp", "home", "warm_start"}
    svr = study["initializers"]["svr"]
    assert svr["true_pose_share"] == 1.0 and svr["batch"]["true_pose_share"] == 1.0
    assert svr["max_leg_residual_m"] < 1e-10
    assert svr["initial_guess_error"]["position_rms_mm"] < 1.0
    assert study["initializers"]["warm_start"]["lm_iterations"]["median"] <= 2
    assert svr["scipy_lm"]["points"] == 10 and svr["scipy_lm"]["true_pose_share"] == 1.0
    for row in study["initializers"].values():
        assert row["lm_time"]["median_us"] > 0 and row["scipy_lm"]["median_us"] > 0


def test_generate_model(tmp_path):
    out = tmp_path / "model.sdf"
    table1 = str(model_file("gsp_table1.yaml"))
    assert main(["generate-model", "--geometry", table1, "--out", str(out)]) == 0
    assert out.read_text() == make_sdf(GspGeometry.default())


def test_bad_arguments_are_refused(tmp_path, capsys):
    assert main(["fk-benchmark", "--points", "0"]) == 2
    assert "positive integer" in capsys.readouterr().err
    bad = tmp_path / "bad.yaml"
    bad.write_text("base_points: 3\n")
    assert main(["generate-model", "--geometry", str(bad), "--out", str(tmp_path / "x")]) == 2
    assert "gsp-drake: error:" in capsys.readouterr().err


def test_the_installed_console_script_runs_a_simulation(tmp_path):
    """The ``gsp-drake`` entry point the install put beside this Python, from another folder."""
    script = Path(sys.executable).with_name("gsp-drake")
    assert script.exists(), f"no gsp-drake entry point beside {sys.executable}"
    scenario = tmp_path / "short.yaml"
    scenario.write_text(model_scenario("vertical_lift").replace("duration: 2.0",
                                                                "duration: 0.1"))
    done = subprocess.run([str(script), "simulate", "--scenario", str(scenario),
                           "--controller", "pd", "--out", "out"],
                          capture_output=True, text=True, cwd=tmp_path, timeout=300)
    assert done.returncode == 0, done.stderr
    metrics = json.loads((tmp_path / "out" / "short_pd.json").read_text())
    assert metrics["simulated_time_s"] == 0.1
    refused = subprocess.run([str(script), "simulate", "--scenario", "hover", "--controller",
                              "pd"], capture_output=True, text=True, cwd=tmp_path, timeout=300)
    assert refused.returncode == 2 and "unknown scenario 'hover'" in refused.stderr


def model_scenario(name):
    from gsp_drake.resources import scenario_dir

    return (scenario_dir() / f"{name}.yaml").read_text()
