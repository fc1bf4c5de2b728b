"""The thin command line: ``gsp-drake --help`` and every sub-command's ``--help`` load no
Drake, numpy, matplotlib or Dask (so they answer at once; ``scripts/cli_help_benchmark.py``
times them); the names and defaults ``--help`` states without importing the library are the
library's; argparse lives in ``gsp_drake/cli/`` only; the number types and the flag names of
the library's messages."""

import argparse
import ast
import inspect
import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

import gsp_drake
from gsp_drake.cli import build_parser, choices, common, main

PACKAGE = Path(gsp_drake.__file__).resolve().parent
HEAVY = ("pydrake", "numpy", "scipy", "matplotlib", "dask", "distributed", "sklearn",
         "optuna", "tqdm", "yaml")

# In a fresh interpreter: every command's --help (found from the parser, so a new command is
# covered), then which heavy modules got imported.
_PROBE = f"""
import contextlib, io, json, sys
from gsp_drake.cli import build_parser, main

def commands(parser, path):
    for action in parser._actions:
        if isinstance(action, type(parser._subparsers._group_actions[0])):
            for name, sub in action.choices.items():
                yield [*path, name]
                if sub._subparsers is not None:
                    yield from commands(sub, [*path, name])

parser = build_parser()
statuses = {{}}
for argv in [[], *commands(parser, [])]:
    with contextlib.redirect_stdout(io.StringIO()) as out:
        statuses[" ".join(argv)] = (main([*argv, "--help"]), len(out.getvalue()))
loaded = sorted(m for m in {HEAVY!r} if m in sys.modules)
print(json.dumps({{"statuses": statuses, "loaded": loaded}}))
"""


def test_every_help_loads_nothing_heavy():
    done = subprocess.run([sys.executable, "-c", _PROBE], capture_output=True, text=True,
                          check=True, timeout=120)
    found = json.loads(done.stdout)
    statuses = found["statuses"]
    assert {"", "simulate", "reproduce", "sweep", "score", "tune", "cue", "calibrate",
            "calibrate fit", "calibrate plan", "calibrate simulate", "hardware-sim", "control",
            "lcm-key", "workspace", "fk-benchmark", "generate-model"} <= set(statuses)
    for command, (status, length) in statuses.items():
        assert status == 0 and length > 100, (command, status, length)  # the help printed
    assert found["loaded"] == [], f"--help imported {found['loaded']}"


def test_the_probe_sees_a_heavy_import():
    # The check above is not vacuous: a --help that imports numpy is caught.
    probe = _PROBE.replace("parser = build_parser()", "import numpy\nparser = build_parser()")
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                          check=True, timeout=120)
    assert json.loads(done.stdout)["loaded"] == ["numpy"]


def test_the_help_choices_are_the_library_s():
    from gsp_drake.control import registry
    from gsp_drake.simulation.scenarios import scenario_names

    assert choices.SHIPPED_CONTROLLERS == tuple(registry.CONTROLLERS)
    assert choices.ENTRY_POINT_GROUP == registry.ENTRY_POINT_GROUP
    assert choices.controller_names()[:len(registry.CONTROLLERS)] == list(registry.CONTROLLERS)
    assert choices.scenario_names() == scenario_names()
    assert len(choices.scenario_names()) >= 3


def _action(argv, dest):
    """The action of option ``dest`` in the parser of the command ``argv``."""
    parser = build_parser()
    for word in argv:
        parser = parser._subparsers._group_actions[0].choices[word]
    return next(a for a in parser._actions if a.dest == dest)


def _stated_defaults():
    """(command, option, the default its --help states, the library's default)."""
    from gsp_drake.calibration import model, plan, report
    from gsp_drake.hardware import programs
    from gsp_drake.paper import fk_study, reproduction, workspace_report
    from gsp_drake.sweeps import spec, sweep

    seed = inspect.signature(fk_study.run_study).parameters["seed"].default
    return [(["fk-benchmark"], "points", reproduction.DEFAULT_FK_POINTS),
            (["fk-benchmark"], "seed", seed),
            (["reproduce"], "fk_points", reproduction.DEFAULT_FK_POINTS),
            (["sweep"], "max_runs", spec.DEFAULT_MAX_RUNS),
            (["sweep"], "scheduler_timeout", sweep.DEFAULT_SCHEDULER_TIMEOUT_S),
            (["score"], "scheduler_timeout", sweep.DEFAULT_SCHEDULER_TIMEOUT_S),
            (["tune"], "scheduler_timeout", sweep.DEFAULT_SCHEDULER_TIMEOUT_S),
            (["hardware-sim"], "wait_for_controller", programs.DEFAULT_WAIT_S),
            (["control"], "wait", programs.DEFAULT_WAIT_S),
            (["workspace"], "leg_stiffness", workspace_report.LEG_STIFFNESS_N_PER_M),
            (["calibrate", "fit"], "holdout", report.DEFAULT_HOLDOUT),
            (["calibrate", "fit"], "tolerance", model.RELATIVE_SINGULAR_TOLERANCE),
            (["calibrate", "fit"], "seed", 0),
            (["calibrate", "plan"], "candidates", plan.PLAN_CANDIDATES),
            (["calibrate", "plan"], "translation", plan.PLAN_TRANSLATION),
            (["calibrate", "plan"], "rotation_deg", plan.PLAN_ROTATION_DEG),
            (["calibrate", "simulate"], "seed", 0)]


@pytest.mark.parametrize(("argv", "dest", "value"), _stated_defaults(),
                         ids=[f"{' '.join(a)} {d}" for a, d, _ in _stated_defaults()])
def test_the_defaults_help_states_are_the_library_s(argv, dest, value):
    # The command passes only what the user gave: the library's default applies to the rest.
    action = _action(argv, dest)
    assert action.default is None
    stated = re.search(r"default:? ([0-9][0-9.e+-]*)", action.help)
    assert stated and float(stated.group(1)) == value, (action.help, value)


def test_a_library_default_is_used_when_the_option_is_not_given():
    from gsp_drake.calibration import report

    args = build_parser().parse_args(["calibrate", "m.csv", "--out", "d"])
    passed = common.given(holdout=args.holdout, seed=args.seed, tolerance=args.tolerance)
    assert passed == {}  # so calibrate_measurements' own defaults apply
    defaults = inspect.signature(report.calibrate_measurements).parameters
    assert defaults["holdout"].default == report.DEFAULT_HOLDOUT


def test_only_the_command_line_imports_argparse():
    importers = []
    for path in PACKAGE.rglob("*.py"):
        if path.relative_to(PACKAGE).parts[0] == "cli":
            continue
        for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else \
                [node.module] if isinstance(node, ast.ImportFrom) else []
            if "argparse" in names:
                importers.append(str(path.relative_to(PACKAGE)))
    assert importers == []


@pytest.mark.parametrize(("kind", "good", "bad"), [
    (common.positive_float, [("2.5", 2.5), ("1e-9", 1e-9)], ["0", "-1", "nan", "inf", "x"]),
    (common.positive_int, [("1", 1), ("40", 40)], ["0", "-2", "1.5", "x"]),
    (common.non_negative_float, [("0", 0.0), ("3", 3.0)], ["-1", "nan", "inf", "x"]),
    (common.non_negative_int, [("0", 0), ("7", 7)], ["-1", "0.5", "x"]),
    (common.fraction, [("0", 0.0), ("0.3", 0.3)], ["1", "-0.1", "nan", "x"]),
])
def test_the_number_types(kind, good, bad):
    for text, value in good:
        assert kind(text) == value
    for text in bad:
        with pytest.raises(argparse.ArgumentTypeError, match=f"^must be .*, got '?{text}'?$"):
            kind(text)


def test_library_messages_name_the_flags():
    flags = {"rotation_deg": "--rotation-deg", "key_file": "--key"}
    assert common.as_flags("`rotation_deg` 25 and `key_file`: `other` stays", flags) == \
        "--rotation-deg 25 and --key: `other` stays"


def test_a_parameter_is_named_by_its_flag_end_to_end(tmp_path, capsys):
    # hardware-sim's library says `key_file` and `insecure`; the command --key and --insecure
    # (its --key is named otherwise than the library's parameter).
    key = tmp_path / "k"
    assert main(["lcm-key", str(key)]) == 0
    capsys.readouterr()
    assert main(["hardware-sim", "--scenario", "complex_trajectory", "--out", str(tmp_path),
                 "--key", str(key), "--insecure"]) == 2
    assert capsys.readouterr().err == ("gsp-drake: error: --key and --insecure: give one of "
                                       "them\n")


def test_the_entry_points_load_lazily_and_refuse_naming_their_parameter(tmp_path):
    probe = ("import sys, gsp_drake.paper, gsp_drake.cueing, gsp_drake.calibration\n"
             "assert 'pydrake' not in sys.modules and 'numpy' not in sys.modules\n"
             "assert gsp_drake.cueing.MANOEUVRES[0] == 'braking_stop'\n"
             "from gsp_drake.paper import reproduce\n"
             "assert callable(reproduce) and callable(gsp_drake.paper.reproduce)\n"
             "assert callable(gsp_drake.cueing.cue)\n"
             "assert callable(gsp_drake.calibration.calibrate_measurements)\n"
             "assert 'pydrake' in sys.modules\n")
    subprocess.run([sys.executable, "-c", probe], check=True, timeout=120)
    import gsp_drake.cueing
    import gsp_drake.paper
    from gsp_drake.errors import InputError

    blocked = tmp_path / "a_file"
    blocked.write_text("")
    with pytest.raises(InputError, match="^`out` .*a_file/out: cannot write there"):
        gsp_drake.paper.reproduce(out=blocked / "out")
    with pytest.raises(InputError, match="^`fk_points` must be a positive integer, got 0"):
        gsp_drake.paper.reproduce(out=tmp_path, fk_points=0)
    with pytest.raises(InputError, match="no such file, nor a shipped manoeuvre"):
        gsp_drake.cueing.cue("no_such_manoeuvre", out=tmp_path)
    assert list(tmp_path.iterdir()) == [blocked]


# A flag in a string of the library's code (not a docstring): `--out`, `--max-runs N`, ...
_FLAG = re.compile(r"(?<![\w-])--[a-z][a-z0-9-]*")


def _flags_in_strings(tree: ast.AST) -> list[tuple[int, str]]:
    """(line, flag) of each flag in a string constant or f-string part that is no docstring."""
    docstrings = {id(body[0].value) for node in ast.walk(tree)
                  if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef,
                                       ast.AsyncFunctionDef))
                  and (body := node.body) and isinstance(body[0], ast.Expr)
                  and isinstance(body[0].value, ast.Constant)}
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Constant) and isinstance(node.value, str) \
                and id(node) not in docstrings:
            found += [(node.lineno, flag) for flag in _FLAG.findall(node.value)]
    return found


def test_no_library_message_names_a_flag():
    named = []
    for path in PACKAGE.rglob("*.py"):
        parts = path.relative_to(PACKAGE).parts
        if parts[0] in ("cli", "lcmtypes"):
            continue
        tree = ast.parse(path.read_text(), filename=str(path))
        named += [f"{path.relative_to(PACKAGE)}:{line}: {flag}"
                  for line, flag in _flags_in_strings(tree)]
    assert named == []


def test_the_flag_scan_sees_a_flag():
    # The scan above is not vacuous: a message's flag is found, a docstring's is not.
    tree = ast.parse('def f(n):\n    """Reads --out."""\n    raise ValueError(f"{n}: use --new")\n')
    assert _flags_in_strings(tree) == [(3, "--new")]


def test_a_library_log_line_names_the_flag_on_the_command_line(capsys):
    args = build_parser().parse_args(["sweep", "spec.yaml", "--out", "d"])
    common.say(args)("note: `workers` 9 is more than the 2 cores here; `new` `other`")
    assert capsys.readouterr().out == "note: --workers 9 is more than the 2 cores here; " \
        "--new `other`\n"
    args = build_parser().parse_args(["hardware-sim", "--scenario", "hover", "--out", "d"])
    common.say(args, prefix="gsp-drake: ")("is `control` running (the same `key_file`)?")
    assert capsys.readouterr().out == "gsp-drake: is gsp-drake control running (the same " \
        "--key)?\n"


def test_a_file_s_message_says_the_parameter_in_words():
    from gsp_drake.errors import in_words

    assert in_words("give both programs the same `duration` (with the same `key_file`?)") == \
        "give both programs the same duration (with the same key file?)"


def test_score_tune_and_sweep_are_one_call_each_refusing_before_any_work(tmp_path):
    probe = ("import sys, gsp_drake.scoring, gsp_drake.sweeps\n"
             "assert 'pydrake' not in sys.modules and 'numpy' not in sys.modules\n"
             "from gsp_drake.scoring import score, tune\n"
             "from gsp_drake.sweeps import sweep_study\n"
             "assert callable(score) and callable(tune) and callable(sweep_study)\n"
             "assert 'pydrake' in sys.modules\n")
    subprocess.run([sys.executable, "-c", probe], check=True, timeout=120)
    import gsp_drake.scoring
    import gsp_drake.sweeps
    from gsp_drake.errors import InputError, RunFailedError
    from gsp_drake.sweeps.sweep import SchedulerError

    out = tmp_path / "out"
    with pytest.raises(InputError, match="^`controllers`: a controller is named twice$"):
        gsp_drake.scoring.score(["pd", "pd"], out=out)
    with pytest.raises(InputError, match="^`scheduler` 'nonsense': not a scheduler address"):
        gsp_drake.scoring.score("pd", out=out, scheduler="nonsense")
    objective = {"parameters": {"kp": {"low": 500.0, "high": 20000.0, "log": True}},
                 "minimize": {"case2_error_m": 1.0}}
    with pytest.raises(InputError, match="^`trials` must be a positive integer, got 0$"):
        gsp_drake.scoring.tune("pd", objective, out, trials=0)
    with pytest.raises(InputError, match="^`workers` must be a positive integer, got 0$"):
        gsp_drake.scoring.tune("pd", objective, out, trials=1, workers=0)
    with pytest.raises(InputError, match="^`scheduler` 'nonsense': not a scheduler address"):
        gsp_drake.sweeps.sweep_study(spec="robustness", out=out, scheduler="nonsense")
    with pytest.raises(InputError, match="runs .* are more than `max_runs` 10; raise it with "
                                         "`max_runs` N"):
        gsp_drake.sweeps.sweep_study(spec="robustness", out=out, max_runs=10)
    assert not out.exists()  # nothing made before the refusal
    assert issubclass(SchedulerError, RunFailedError)  # a lost scheduler: exit 1, one line
