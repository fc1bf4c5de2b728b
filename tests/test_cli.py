import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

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


BAD_INPUTS = [  # docs/bad-input.md: "bad input tried -> what the user sees"
    ("name: [unclosed\n", [], "malformed scenario file .*: expected ',' or ']'"),
    ("duration: 1e9\n", [], r"duration = 1000000000.0: 1e\+12 steps .* would log [0-9.]+ PiB"),
    ("time_step: 0.5\n", [], r"time_step = 0.5: must be in \(0, 0.01\]"),
    ("duration: two\n", [], "duration = 'two': must be a number"),
    ("wind: 3\n", [], r"The fields \['wind'\] were unknown"),
    ("faults: {failed_leg: 9, failed_time: 1.0}\n", [], "faults.failed_leg = 9"),
    ("duration: 0.1\n", ["--out", "/proc/results"], "--out /proc/results: cannot write there"),
]


@pytest.mark.parametrize("text, extra, message", BAD_INPUTS)
def test_bad_input_is_refused_in_one_line_before_running(tmp_path, capsys, text, extra,
                                                         message):
    scenario = tmp_path / "bad.yaml"
    scenario.write_text(text)
    out = ["--out", str(tmp_path / "out")] if not extra else extra
    assert main(["simulate", "--scenario", str(scenario), "--controller", "pd", *out]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("gsp-drake: error:"), err
    assert re.search(message, err), err
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").iterdir())


def test_a_diverging_run_is_reported_not_measured(tmp_path, capsys):
    scenario = tmp_path / "push.yaml"
    scenario.write_text("duration: 0.5\ndisturbance: {force: [0.0, 0.0, 1.0e6]}\n")
    assert main(["simulate", "--scenario", str(scenario), "--controller", "pd",
                 "--out", str(tmp_path)]) == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "diverged at t = 0.0010 s (loop_closure_gaps)" in err
    metrics = json.loads((tmp_path / "push_pd.json").read_text())
    assert metrics["status"] == "diverged" and metrics["signal"] == "loop_closure_gaps"
    assert "average_tracking_error_m" not in metrics
    assert not (tmp_path / "push_pd.png").exists()


def test_a_push_to_the_stroke_is_an_event_of_a_valid_run(tmp_path):
    scenario = tmp_path / "press.yaml"
    scenario.write_text("duration: 1.0\ndisturbance: {force: [0.0, 0.0, -1500.0]}\n")
    assert main(["simulate", "--scenario", str(scenario), "--controller", "pd",
                 "--out", str(tmp_path)]) == 0
    metrics = json.loads((tmp_path / "press_pd.json").read_text())
    assert metrics["status"] == "ok"
    legs = [event["leg"] for event in metrics["events"]["stroke_limit"]]
    assert legs == [1, 2, 3, 4, 5, 6]
    assert all(e["first_time_s"] < 0.5 and e["total_time_s"] > 0.1
               for e in metrics["events"]["stroke_limit"])


def test_an_interrupted_reproduce_says_what_completed(tmp_path, capsys, monkeypatch):
    from gsp_drake.paper import cases

    real, calls = cases.run_scenario, []

    def interrupted_after_two(scenario, controller, **options):
        if len(calls) == 2:
            raise KeyboardInterrupt
        calls.append(controller)
        scenario = cases.load_scenario(scenario)
        scenario.duration = 0.05
        return real(scenario, controller, **options)

    monkeypatch.setattr(cases, "run_scenario", interrupted_after_two)
    assert main(["reproduce", "--out", str(tmp_path)]) == 130
    err = capsys.readouterr().err
    assert "interrupted after 2 of 15 runs (vertical_lift/pd, vertical_lift/adaptive_pid)" in err
    assert "written to" in err and "nothing" in err
    assert not [p for p in tmp_path.iterdir() if not p.name.startswith(".")]


def test_files_are_whole_or_absent(tmp_path, monkeypatch):
    from gsp_drake import files

    target = tmp_path / "metrics.json"
    files.write_json(target, {"a": 1})

    def crash(path, **arrays):
        Path(path).write_bytes(b"half")
        raise OSError("disk full")

    monkeypatch.setattr(files.np, "savez_compressed", crash)
    with pytest.raises(OSError, match="disk full"):
        files.save_npz(tmp_path / "signals.npz", x=[1.0])
    assert not (tmp_path / "signals.npz").exists()
    assert list(p.name for p in tmp_path.iterdir()) == ["metrics.json"]  # no temporary left
    with pytest.raises(ValueError):  # NaN is refused, not written as invalid JSON
        files.write_json(target, {"a": float("nan")})
    assert json.loads(target.read_text()) == {"a": 1}


def test_a_run_shorter_than_the_plots_smoothing_window(tmp_path):
    """Found by the fuzz test: a 10 ms run (11 samples, under the 20 ms moving average)."""
    scenario = tmp_path / "blink.yaml"
    scenario.write_text("duration: 0.01\n")
    assert main(["simulate", "--scenario", str(scenario), "--controller", "pd",
                 "--out", str(tmp_path)]) == 0
    assert (tmp_path / "blink_pd.png").exists()


def test_version_and_a_light_package_import(capsys):
    import subprocess
    import sys

    import gsp_drake

    assert main(["--version"]) == 0
    assert capsys.readouterr().out.strip() == f"gsp-drake {gsp_drake.__version__}"
    from importlib.metadata import version

    assert gsp_drake.__version__ == version("gsp-drake")  # one place: pyproject.toml
    # The package's names load on first use: importing it loads no Drake.
    probe = ("import sys, gsp_drake; assert 'pydrake' not in sys.modules; "
             "from gsp_drake import LegController; assert 'pydrake' in sys.modules")
    subprocess.run([sys.executable, "-c", probe], check=True)
