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


def test_a_new_geometry_s_training_says_so_on_stderr(tmp_path, capsys, monkeypatch):
    """The closed loop's estimator trains the FK guess of a geometry it has none for (~40 s
    at the default size; 60 poses here) and says so, once: the cached one is silent."""
    import dataclasses

    from gsp_drake.kinematics import initializers
    from gsp_drake.stack.estimator import FkEstimator

    real = initializers.SvrInitializer.train.__func__

    def quick(cls, geometry, workspace=None, parameters=None, seed=0):
        return real(cls, geometry, workspace, initializers.SvrParameters(samples=60), seed)

    monkeypatch.setattr(initializers.SvrInitializer, "train", classmethod(quick))
    monkeypatch.setenv("GSP_DRAKE_CACHE", str(tmp_path))
    table1 = GspGeometry.default()
    moved = dataclasses.replace(table1, home_position=table1.home_position + [0.0, 0.0, 1e-3])
    assert moved.fingerprint() != table1.fingerprint()
    FkEstimator(moved, period=1e-3)
    err = capsys.readouterr().err
    assert "gsp-drake: training the FK guess (svr) for this geometry" in err, err
    assert "~40 s, cached after in" in err and "trained the FK guess (svr) in" in err
    assert len(list(tmp_path.glob("svr-*.npz"))) == 1
    FkEstimator(moved, period=1e-3)
    assert "training" not in capsys.readouterr().err


def test_reproduce_says_what_it_does_before_the_first_compile(tmp_path, capsys, monkeypatch):
    from gsp_drake.paper import cases

    def interrupted(scenario, controller, **options):
        raise KeyboardInterrupt

    monkeypatch.setattr(cases, "run_scenario", interrupted)
    assert main(["reproduce", "--out", str(tmp_path)]) == 130
    first = capsys.readouterr().out.splitlines()[0]
    assert first.startswith(f"reproducing the paper into {tmp_path}: Cases 1-3"), first
    assert "compiles the numba kernels first (~20 s, cached after)" in first


def _parsers(parser, path):
    """(the command's words, its parser) for gsp-drake and every sub-command under it."""
    import argparse

    yield path, parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield from _parsers(sub, [*path, name])


def _lacking(parser):
    """What the parser's options lack: a help, or (an option taking a value that is not
    required) its default in that help."""
    import argparse

    for action in parser._actions:
        if isinstance(action, (argparse._HelpAction, argparse._VersionAction,
                               argparse._SubParsersAction)):
            continue
        name = max(action.option_strings, key=len) if action.option_strings else action.dest
        if not action.help:
            yield f"{name}: no help"
        elif action.option_strings and action.nargs != 0 and not action.required \
                and "default" not in action.help:
            yield f"{name}: no default in its help"


def _commands():
    from gsp_drake.cli import COMMANDS

    return [command.__name__.rsplit(".", 1)[-1].replace("_", "-") for command in COMMANDS]


@pytest.mark.parametrize("command", _commands())
def test_every_command_has_a_description_and_every_option_its_help_and_default(command):
    from gsp_drake.cli import build_parser

    found = [(path, parser) for path, parser in _parsers(build_parser(), ["gsp-drake"])
             if path[1:2] == [command]]
    assert found, command
    lacking = []
    for path, parser in found:
        if not (parser.description or "").strip():
            lacking.append(f"{' '.join(path)}: no description")
        lacking += [f"{' '.join(path)} {what}" for what in _lacking(parser)]
    assert not lacking, "\n".join(lacking)


def test_a_command_s_description_is_its_one_line_help():
    from gsp_drake.cli import build_parser

    described = {" ".join(path): parser.description
                 for path, parser in _parsers(build_parser(), ["gsp-drake"])}
    assert len(described) >= 17  # gsp-drake, its 13 commands and calibrate's three
    assert described["gsp-drake simulate"] == "Run one scenario with one controller."
    assert described["gsp-drake calibrate plan"].startswith("Plan N reachable poses")
    assert all("\n" not in text for text in described.values())


def test_the_check_of_helps_sees_a_missing_default():
    import argparse

    parser = argparse.ArgumentParser()
    parser.add_argument("--out", default="results", help="the folder")
    parser.add_argument("--flag", action="store_true", help="a switch")
    parser.add_argument("--name", required=True, help="a name")
    parser.add_argument("--bare")
    assert list(_lacking(parser)) == ["--out: no default in its help", "--bare: no help"]


def test_a_bare_gsp_drake_prints_its_usage(capsys):
    assert main([]) == 2
    printed = capsys.readouterr().out
    assert printed.startswith("usage: gsp-drake") and "simulate" in printed
    assert "Run 'gsp-drake COMMAND --help'" in printed


def test_simulate_without_a_controller_runs_the_proposed_one_briefly(tmp_path, capsys):
    overlay = "duration: 0.05"
    assert main(["simulate", "--scenario", "complex_trajectory", "--scenario-text", overlay,
                 "--out", str(tmp_path)]) == 0
    printed = capsys.readouterr().out
    assert ("simulating complex_trajectory with finite_time_smc (the paper's proposed "
            "controller: the scenario names none)") in printed
    assert len(printed.splitlines()) < 15 and "{" not in printed, printed
    assert "status ok" in printed and "average tracking error" in printed
    stem = tmp_path / "complex_trajectory_finite_time_smc"
    assert f"wrote {stem}.json, {stem}.npz, {stem}.png" in printed
    assert main(["simulate", "--scenario", "complex_trajectory", "--scenario-text", overlay,
                 "--controller", "pd", "--verbose", "--out", str(tmp_path)]) == 0
    printed = capsys.readouterr().out
    assert "simulating complex_trajectory with pd (0.05 s)" in printed
    start, end = printed.index("{"), printed.rindex("}") + 1
    metrics = json.loads(printed[start:end])
    assert metrics == json.loads((tmp_path / "complex_trajectory_pd.json").read_text())
