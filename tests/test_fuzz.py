"""Property-based tests (Hypothesis) of what a user can type: scenario fields and CLI
arguments. Whatever the input, the CLI answers with 0 (a valid run, its metrics finite), 1 (a
run that diverged: a status, never metrics) or 2 (refused in one line, nothing written), and
never with a traceback."""

import json
import math

import pytest
from hypothesis import HealthCheck, event, example, given, settings
from hypothesis import strategies as st

from gsp_drake.cli import main

SETTINGS = settings(max_examples=60, deadline=None, derandomize=True,
                    suppress_health_check=[HealthCheck.function_scoped_fixture,
                                           HealthCheck.too_slow])

numbers = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True, width=64),
    st.sampled_from([0.0, -1.0, 1e-9, 1e9, 0.5, 2.0]),
    st.integers(-3, 10),
    st.sampled_from(["abc", "[1, 2", "{", "", "null", "[]"]),
)
short = st.sampled_from([0.01, 0.02, 0.03])


def mostly(valid):
    """Valid values nine times in ten, anything else the tenth."""
    return st.one_of(*([valid] * 9), numbers)


FIELDS = {
    "duration": mostly(short),
    "time_step": mostly(st.sampled_from([0.001, 0.002, 0.005, 0.01])),
    "fk_mode": st.sampled_from(["warm", "warm", "svr", "cold"]),
    "uncertainty": st.fixed_dictionaries({"mass_scale": mostly(st.floats(0.5, 3.0))}),
    "disturbance": st.fixed_dictionaries({"force": st.one_of(
        *([st.lists(st.floats(-1e6, 1e6), min_size=3, max_size=3)] * 9),
        st.lists(numbers, max_size=4))}),
    "faults": st.fixed_dictionaries({}, optional={
        "sensor_noise_std": mostly(st.floats(0, 1e-3)),
        "sensor_resolution": mostly(st.floats(0, 1e-3)),
        "sensor_delay_steps": mostly(st.integers(0, 5)),
        "failed_leg": mostly(st.integers(1, 6)),
        "failed_time": mostly(st.floats(0, 0.02)),
        "dropped_leg": st.integers(1, 6), "dropped_time": st.floats(0, 0.02),
        "force_saturation": mostly(st.floats(1, 100))}),
}


def _yaml_value(value):
    if isinstance(value, str):
        return value
    if isinstance(value, float) and not math.isfinite(value):
        return {math.inf: ".inf", -math.inf: "-.inf"}.get(value, ".nan")
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k}: {_yaml_value(v)}" for k, v in value.items()) + "}"
    if isinstance(value, list):
        return "[" + ", ".join(_yaml_value(v) for v in value) + "]"
    return repr(value)


def _check_outcome(code, out):
    event(f"exit {code}")
    written = sorted(p.name for p in out.glob("*.json")) if out.exists() else []
    assert code in (0, 1, 2)
    if code == 2:
        assert not written, f"a refused input wrote {written}"
        return
    (metrics_file,) = written
    metrics = json.loads(metrics_file and (out / metrics_file).read_text())
    if code == 0:
        assert metrics["status"] == "ok"
        flat = json.dumps(metrics)
        assert "NaN" not in flat and "Infinity" not in flat
        assert all(math.isfinite(v) for v in metrics["average_tracking_error_m"])
    else:
        assert metrics["status"] == "diverged" and "average_tracking_error_m" not in metrics


@pytest.mark.slow
@SETTINGS
@given(fields=st.fixed_dictionaries({}, optional=FIELDS),
       controller=st.sampled_from(["pd", "finite_time_smc", "linear_smc", "mpc"]))
@example(fields={"disturbance": {"force": [0.0, 0.0, 1e6]}}, controller="pd")  # diverges
@example(fields={"faults": {"dropped_leg": 2, "dropped_time": 0.01}}, controller="pd")
@example(fields={"duration": 1e9}, controller="pd")  # logs too large: refused
def test_no_scenario_gives_a_traceback_a_nan_or_metrics_of_a_diverged_run(
        tmp_path_factory, capsys, fields, controller):
    folder = tmp_path_factory.mktemp("fuzz")
    fields.setdefault("duration", 0.02)
    text = "".join(f"{key}: {_yaml_value(value)}\n" for key, value in fields.items())
    text += "trajectory:\n  z:\n    - {kind: constant, amplitude: 0.02}\n"
    scenario = folder / "fuzz.yaml"
    scenario.write_text(text)
    out = folder / "out"
    code = main(["simulate", "--scenario", str(scenario), "--controller", controller,
                 "--out", str(out)])
    err = capsys.readouterr().err.strip()
    if code == 2:
        assert len(err.splitlines()) == 1 and err.startswith("gsp-drake: error:"), err
        event(err.split(":")[-2][-40:] if "=" in err else err[:60])
    _check_outcome(code, out)


WORDS = st.sampled_from(["simulate", "fk-benchmark", "generate-model", "reproduce",
                         "--scenario", "--controller", "--out", "--points", "--fk-points",
                         "--geometry", "--seed", "vertical_lift", "pd", "mpc", "0", "-1",
                         "abc", "/proc/none", "", "--help-me"])


@pytest.mark.slow
@SETTINGS
@given(argv=st.lists(WORDS, max_size=6))
def test_no_command_line_gives_a_traceback(tmp_path_factory, argv, capsys):
    # Nothing here may start a long job: a valid reproduce or FK study is cut out.
    if ("reproduce" in argv or "fk-benchmark" in argv) and not any(
            bad in argv for bad in ("0", "-1", "abc")):
        return
    if argv[:1] == ["simulate"] and "vertical_lift" in argv:
        return  # a whole 2 s case: the scenario test above covers runs
    folder = tmp_path_factory.mktemp("cli")
    argv = [str(folder / "x") if word == "" else word for word in argv]
    code = main(argv)
    event(f"exit {code}")
    assert code in (0, 1, 2)
    err = capsys.readouterr().err.strip()
    if code == 2 and err:
        assert len(err.splitlines()) == 1 and err.startswith("gsp-drake: error:"), err
