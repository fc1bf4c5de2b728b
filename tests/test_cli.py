import json
import subprocess
import sys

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


def test_console_script_runs():
    done = subprocess.run([sys.executable, "-m", "gsp_drake.cli", "--help"],
                          capture_output=True, text=True, check=True)
    assert "fk-benchmark" in done.stdout
