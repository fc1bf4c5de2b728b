"""Inputs that ended in a traceback or a wrong report (issue 28, item 6; the calibration rows
are in tests/test_calibration.py): each is a one-line refusal or an honest report now."""

import errno
import os
import tracemalloc

import numpy as np
import pytest

from gsp_drake import files
from gsp_drake.cueing import motion_csv
from gsp_drake.cueing.report import read_cueing_parameters
from gsp_drake.errors import InputError, RunFailedError
from gsp_drake.scoring import scorecard, study
from gsp_drake.scoring.battery import Scorecard
from gsp_drake.simulation.scenarios import MAX_BASE_CHAIN, load_scenario
from gsp_drake.sweeps.results_file import folder_lock

HEADER = "t,fx,fy,fz,wx,wy,wz\n"


# ----------------------------------------------------------------------------- YAML
def test_yaml_12_floats_read_as_numbers_in_every_file(tmp_path):
    """YAML 1.1 (PyYAML) read `1e6`, `1e+6` and `1.0e6` as text: "must be a number"."""
    data = files.parse_yaml("a: 1e6\nb: -2.5E-3\nc: 1e+6\nd: 1.0e6\ne: 3\nf: '1e6'\n", "t")
    assert data == {"a": 1e6, "b": -2.5e-3, "c": 1e6, "d": 1e6, "e": 3, "f": "1e6"}
    assert type(data["e"]) is int
    path = tmp_path / "cueing.yaml"
    path.write_text("translational_frequency: 1e6\ntilt_frequency: 1.25e+0\n")
    parameters = read_cueing_parameters(path)
    assert parameters.translational_frequency == (1e6, 1e6, 1e6)
    assert parameters.tilt_frequency == 1.25


def test_yaml_nested_over_100_levels_is_refused_by_name(tmp_path):
    """5000 levels were a RecursionError in PyYAML's composer."""
    files.parse_yaml("a: " + "[" * 99 + "]" * 99, "t")  # 100 levels: accepted
    path = tmp_path / "deep.yaml"
    path.write_text("a: " + "[" * 5000 + "]" * 5000 + "\n")
    with pytest.raises(ValueError, match=f"malformed scenario file {path}: nested more than "
                                         "100 levels deep at line 1, column 103"):
        load_scenario(path)


# ----------------------------------------------------------------------------- scenarios
def _chain(folder, links):
    """s{links}.yaml, whose `base:` chain is ``links`` links long (ending at a shipped one)."""
    (folder / "s0.yaml").write_text("base: vertical_lift\n")
    for k in range(1, links):
        (folder / f"s{k}.yaml").write_text(f"base: s{k - 1}.yaml\n")
    return folder / f"s{links - 1}.yaml"


def test_a_base_chain_over_32_deep_is_refused_by_name(tmp_path):
    """1200 deep was a RecursionError."""
    assert load_scenario(_chain(tmp_path, MAX_BASE_CHAIN)).name == f"s{MAX_BASE_CHAIN - 1}"
    top = _chain(tmp_path, MAX_BASE_CHAIN + 1)
    with pytest.raises(ValueError, match=f"scenario {top}: its base chain is more than 32 "
                                         "bases deep"):
        load_scenario(top)


def test_an_unknown_integration_scheme_is_refused_at_load(tmp_path):
    """It passed the checks and failed in ApplySimulatorConfig."""
    path = tmp_path / "s.yaml"
    path.write_text("base: vertical_lift\nsimulator_config: {integration_scheme: nonsense}\n")
    with pytest.raises(ValueError, match=r"simulator_config.integration_scheme = 'nonsense': "
                                         r"must be one of \[.*'runge_kutta3'"):
        load_scenario(path)
    fixed = load_scenario(path, overlay="simulator_config: {integration_scheme: radau3}")
    assert fixed.simulator_config.integration_scheme == "radau3"


def test_a_bad_overlay_value_is_reported_against_the_overlay():
    """It was reported against the shipped scenario's file path."""
    with pytest.raises(ValueError) as error:
        load_scenario("vertical_lift", overlay="{duration: -1}")
    assert str(error.value) == ("`overlay`: scenario vertical_lift: duration = -1.0: must be "
                                "> 0")


# ----------------------------------------------------------------------------- cue
def test_an_over_long_motion_is_refused_from_its_two_ends(tmp_path, monkeypatch):
    """An hour at 1 kHz (92 MB) was parsed whole (33 s, 2.4 GB) before its duration was
    refused; now its first and last lines say it, and the parser never runs."""
    hour = np.arange(0.0, 3600.0 + 1e-9, 0.01)  # 100 Hz: 360,001 lines, ~13 MB
    table = np.column_stack([hour, np.zeros((len(hour), 2)), np.full(len(hour), 9.81),
                             np.zeros((len(hour), 3))])
    path = tmp_path / "hour.csv"
    with open(path, "w") as handle:
        handle.write(HEADER)
        np.savetxt(handle, table, fmt="%.2f", delimiter=",")
    assert path.stat().st_size > 10 * 1024 ** 2

    def never(*args, **kwargs):
        raise AssertionError("parsed")

    monkeypatch.setattr(motion_csv, "parse_motion_csv", never)
    monkeypatch.setattr(files, "read_input_text", never)
    tracemalloc.start()
    try:
        with pytest.raises(ValueError) as error:
            motion_csv.read_motion_csv(path)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert str(error.value).startswith(
        f"motion file {path}: its first and last lines run from t = 0 s to 3600 s: duration = "
        "3600.0: 3.6e+06 steps of 0.001 s would log 8.53 GiB, more than the 2 GiB a run may "
        "use")
    assert peak < 2 * 1024 ** 2, peak


def test_a_motion_of_a_run_s_length_is_still_parsed(tmp_path):
    """The two ends only refuse; a file they do not read plainly is the parser's to word."""
    path = tmp_path / "short.csv"
    path.write_text(HEADER + "0,0,0,9.81,0,0,0\n0.05,0,0,9.81,0,0,0\n0.1,0,0,9.81,0,0,0\n")
    assert motion_csv.read_motion_csv(path).duration == pytest.approx(0.1)
    path.write_text(HEADER + "0,0,0,9.81,0,0,0\n0.05,0,0,9.81,0,0,0\n3600x,0,0,9.81,0,0,0\n")
    with pytest.raises(ValueError, match="column t at line 4 is '3600x': not a number"):
        motion_csv.read_motion_csv(path)


# ----------------------------------------------------------------------------- controllers
def test_score_builds_each_controller_once_before_any_run(tmp_path):
    """Its __init__ raising gave 33 failed runs, exit 0 and a robustness share of 0."""
    out = tmp_path / "out"
    with pytest.raises(InputError, match="controller 'tests.failing_controllers:BrokenInit' "
                                         "failed to build: RuntimeError: no gains"):
        scorecard.score("tests.failing_controllers:BrokenInit", out=out, log=lambda _: None)
    assert not out.exists()


def test_a_controller_failing_in_its_own_code_makes_score_a_failed_run(tmp_path):
    """Its rows are written (the failed runs named), and the command says it in one line."""
    message = ("controller 'mine:Three' failed at status 0 (t = 0 s): returned 3 forces, "
               "expected 6")
    failures = [{"part": "case2", "status": "failed",
                 "message": f"ControllerFailure: {message}"},
                {"part": "noise", "status": "diverged", "message": "the loop diverged"}]
    card = Scorecard("mine:Three", {}, failures)
    with pytest.raises(RunFailedError) as error:
        scorecard._raise_controller_failures([card], tmp_path)
    assert str(error.value) == (f"{message} (battery part case2; its own code failed in 1 "
                                f"battery run(s)): {tmp_path / 'scorecard.md'} counts them "
                                "as failed runs, not measurements")
    scorecard._raise_controller_failures([Scorecard("pd", {}, failures[1:])], tmp_path)


# ----------------------------------------------------------------------------- disk full
def _no_space(*args, **kwargs):
    raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))


def test_a_full_disk_at_the_folder_lock_is_one_line_and_the_lock_is_free(tmp_path,
                                                                       monkeypatch):
    """score's folder lock on a full disk was an OSError traceback."""
    with monkeypatch.context() as patch:
        patch.setattr(os, "pwrite", _no_space)
        with pytest.raises(files.DiskFullError) as error, folder_lock(tmp_path):
            pass
    assert error.value.filename == str(tmp_path / ".lock")
    with folder_lock(tmp_path):  # room again: the same command takes the folder
        assert (tmp_path / ".lock").read_text() == f"{os.getpid()}\n"


def test_a_full_disk_making_the_tune_study_leaves_none_and_the_same_command_resumes(
        tmp_path, monkeypatch):
    """tune left a 48 KB tune.db and then refused the same command ("not a gsp-drake tune
    study") even after space was freed."""
    import optuna
    import sqlalchemy.exc

    objective = {"parameters": {"kp": {"low": 500.0, "high": 20000.0, "log": True}},
                 "minimize": {"case2_error_m": 1.0}}
    plan = study.check_inputs(controller="pd", objective=objective, trials=1,
                              out=tmp_path / "out")
    database = plan.out / study.DATABASE
    real_create = optuna.create_study

    def full(*args, **kwargs):
        real_create(*args, **kwargs)  # the tables and the study are written ...
        raise sqlalchemy.exc.OperationalError("INSERT", {}, Exception(
            "database or disk is full"))  # ... and its attribute meets a full disk

    monkeypatch.setattr(optuna, "create_study", full)
    with pytest.raises(files.DiskFullError) as error, study.opened(plan, log=print):
        pass
    assert error.value.filename == str(database) and not database.exists()
    assert sorted(p.name for p in plan.out.iterdir()) == [".lock"]
    monkeypatch.setattr(optuna, "create_study", real_create)
    # A database cut short by an older version (Optuna's tables, no study) is made anew.
    optuna.storages.RDBStorage(f"sqlite:///{database}").engine.dispose()
    lines: list[str] = []
    with study.opened(plan, log=lines.append) as made:
        assert made.user_attrs[study.STUDY_ATTR]["identity"] == plan.identity
    assert lines == [f"note: {database} holds no study (its creation was cut short): made "
                     "anew"]
    with study.opened(plan, log=lines.append) as again:  # and resumed as any study
        assert again.user_attrs[study.STUDY_ATTR]["sha256"] == \
            made.user_attrs[study.STUDY_ATTR]["sha256"]
    assert len(lines) == 1
