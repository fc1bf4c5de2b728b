"""Controllers by reference: a user's ``module:Class`` on sys.path, ``register_controller``, an
installed entry point (a real ``*.dist-info`` folder that importlib.metadata finds), the
refusals by name, and the paper's five untouched by any of them."""

import itertools

import numpy as np
import pytest

import gsp_drake
from gsp_drake.cli import main
from gsp_drake.control import registry
from gsp_drake.control.registry import (
    CONTROLLERS,
    check_controller,
    clear_controller_cache,
    controller_names,
    make_controller,
    register_controller,
    resolve_controller,
)
from gsp_drake.paper.names import PAPER_CONTROLLERS
from gsp_drake.simulation import build_closed_loop, load_scenario, simulate

USER_MODULE = '''
import dataclasses

import numpy as np

from gsp_drake.control.base import ControllerParameters, LegController, check_nonnegative

BUILT = []  # every controller this module has built


@dataclasses.dataclass
class MyParameters(ControllerParameters):
    kp: float = 700.0
    kd: float = 15.0

    def validate(self):
        check_nonnegative(kp=self.kp, kd=self.kd)


class MyController(LegController):
    """PD again, its parameters type read from __init__'s annotation."""

    uses_model = False

    def __init__(self, parameters: MyParameters | None = None):
        BUILT.append(self)
        super().__init__(parameters or MyParameters())

    def forces(self, context, e1, e2):
        kp, kd = self.parameter_vector(context)
        return -kp * e1 - kd * e2


class Declared(MyController):
    """The parameters type, label and colour as class attributes."""

    parameters_type = MyParameters
    label = "Mine"
    color = "tab:olive"


class Zero(LegController):
    """No parameters at all."""

    uses_model = False

    def forces(self, context, e1, e2):
        return np.zeros(6)


class NotAController:
    pass
'''
_counter = itertools.count()


@pytest.fixture(autouse=True)
def isolated_registry(monkeypatch):
    """Registrations and cached references of one test stay in it."""
    monkeypatch.setattr(registry, "_registered", {})
    clear_controller_cache()
    yield
    clear_controller_cache()


@pytest.fixture
def user_module(tmp_path, monkeypatch):
    """The name of a fresh module (USER_MODULE) written to tmp_path, which is put on sys.path."""
    name = f"gsp_user_controllers_{next(_counter)}"
    (tmp_path / f"{name}.py").write_text(USER_MODULE)
    monkeypatch.syspath_prepend(str(tmp_path))
    return name


def _distribution(folder, name, entry_points):
    """An installed-looking distribution: ``folder/NAME-1.0.dist-info`` with METADATA and
    entry_points.txt (``name = module:Class`` lines of the group gsp_drake.controllers)."""
    info = folder / f"{name}-1.0.dist-info"
    info.mkdir(parents=True)
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {name}\nVersion: 1.0\n")
    lines = "\n".join(f"{key} = {value}" for key, value in entry_points.items())
    (info / "entry_points.txt").write_text(f"[gsp_drake.controllers]\n{lines}\n")


def _short_lift(duration=0.1):
    scenario = load_scenario("vertical_lift")
    scenario.duration = duration
    return scenario.validate()


def test_a_module_class_runs_in_the_closed_loop_with_its_parameters(user_module):
    ref = f"{user_module}:MyController"
    entry = resolve_controller(ref)
    assert entry.parameter_names() == ["kp", "kd"]
    assert entry.label == "MyController" and not entry.uses_model
    controller = make_controller(ref, kp=900.0)
    assert type(controller).__name__ == "MyController"
    loop = build_closed_loop(_short_lift(), controller)
    context = loop.default_context()
    assert loop.controller.get_parameters(context).kp == 900.0
    assert loop.controller.get_parameters(context).kd == 15.0
    run = simulate(loop, context)
    assert run.status == "ok" and run.signals["time"][-1] == pytest.approx(0.1)
    # The same law as the shipped PD with the same gains: the same run to round-off.
    pd = simulate(build_closed_loop(_short_lift(), make_controller("pd", kp=900.0, kd=15.0)))
    np.testing.assert_allclose(run.signals["leg_forces"], pd.signals["leg_forces"],
                               rtol=1e-12, atol=1e-9)
    assert np.abs(run.signals["leg_forces"]).max() > 1.0  # it did push


def test_class_attributes_and_a_class_without_parameters(user_module):
    declared = resolve_controller(f"{user_module}:Declared")
    assert (declared.label, declared.color) == ("Mine", "tab:olive")
    assert declared.make(kd=3.0).parameters.kd == 3.0
    zero = resolve_controller(f"{user_module}:Zero")
    assert zero.parameters_type is None and zero.parameter_names() == []
    assert zero.color in registry.COLOR_CYCLE
    assert zero.make().parameters is None
    with pytest.raises(ValueError, match="has no parameter 'kp'.*declares no parameters type"):
        make_controller(f"{user_module}:Zero", kp=1.0)
    # A shipped class by reference takes the shipped parameters.
    assert make_controller("gsp_drake.control.pd:PdController", kp=5.0).parameters.kp == 5.0


def test_check_controller_validates_without_building_a_leaf_system(user_module):
    import sys

    ref = f"{user_module}:MyController"
    check_controller(ref, {"kp": 10.0, "kd": 1.0})
    built = sys.modules[user_module].BUILT
    assert built == []  # resolved and checked, nothing built
    with pytest.raises(ValueError, match=f"controller '{ref}': kp must be finite and >= 0"):
        check_controller(ref, {"kp": -1.0})
    with pytest.raises(ValueError, match="controller 'pd': kd must be a number, got 'stiff'"):
        check_controller("pd", {"kd": "stiff"})
    with pytest.raises(ValueError, match="'finite_time_smc': h must be one value or six"):
        check_controller("finite_time_smc", {"h": [0.4, 0.4]})
    assert built == []


@pytest.mark.parametrize("ref, message", [
    ("gsp_no_such_module_42:Thing",
     "module 'gsp_no_such_module_42' does not import: ModuleNotFoundError: No module named "
     "'gsp_no_such_module_42'"),
    ("{module}:Missing", "module '{module}' has no 'Missing'"),
    ("{module}:NotAController", "is not a LegController subclass"),
    ("{module}:MyParameters", "is not a LegController subclass"),
    ("gsp_drake.control.base:LegController", "does not implement forces"),
    ("{module}:MyController:extra", "is not a name nor 'package.module:Class'"),
    ("mpc", "unknown controller 'mpc': choose one of"),
])
def test_bad_references_are_refused_by_name(user_module, ref, message):
    ref, message = ref.format(module=user_module), message.format(module=user_module)
    with pytest.raises(ValueError) as refused:
        resolve_controller(ref)
    text = str(refused.value)
    assert message in text and ref in text and "\n" not in text


def test_a_module_that_fails_to_import_is_refused_with_its_error(tmp_path, monkeypatch):
    (tmp_path / "gsp_broken_controller.py").write_text("import numpy\nraise RuntimeError("
                                                       "'calibration file missing')\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    with pytest.raises(ValueError, match="'gsp_broken_controller:C'.*does not import: "
                       "RuntimeError: calibration file missing$"):
        resolve_controller("gsp_broken_controller:C")


def test_an_unknown_parameter_is_refused_by_name(user_module):
    with pytest.raises(ValueError, match=f"controller '{user_module}:MyController' has no "
                       "parameter 'kq': its parameters are \\['kp', 'kd'\\]"):
        make_controller(f"{user_module}:MyController", kq=3.0)
    with pytest.raises(ValueError, match="controller 'pd' has no parameter 'kq'"):
        check_controller("pd", {"kq": 3.0})


def test_register_controller_adds_a_name(user_module):
    import importlib

    cls = importlib.import_module(user_module).MyController
    entry = gsp_drake.register_controller("my_pd", cls, label="My PD", color="k")
    assert controller_names() == [*CONTROLLERS, "my_pd"]
    assert resolve_controller("my_pd") is entry and entry.label == "My PD"
    controller = make_controller("my_pd", kd=2.5)
    assert isinstance(controller, cls) and controller.parameters.kd == 2.5
    run = simulate(build_closed_loop(_short_lift(0.05), "my_pd"))
    assert run.status == "ok"


@pytest.mark.parametrize("name, cls, options, message", [
    ("pd", "MyController", {}, "two controllers named 'pd': the name is taken \\(shipped\\)"),
    ("taken", "MyController", {}, "two controllers named 'taken'.*registered"),
    ("My PD", "MyController", {}, "'My PD' is not a controller name"),
    ("mod:cls", "MyController", {}, "'mod:cls' is not a controller name"),
    ("plain", "NotAController", {}, "'plain'.* is not a LegController subclass"),
    ("bad_colour", "MyController", {"color": "not-a-colour"},
     "color 'not-a-colour' is not a matplotlib colour"),
])
def test_register_controller_refusals(user_module, name, cls, options, message):
    import importlib

    module = importlib.import_module(user_module)
    register_controller("taken", module.Zero)
    with pytest.raises(ValueError, match=message):
        register_controller(name, getattr(module, cls), **options)
    assert controller_names() == [*CONTROLLERS, "taken"]


def test_an_installed_entry_point_resolves_by_name(user_module, tmp_path, monkeypatch):
    site = tmp_path / "site"
    _distribution(site, "gsp_plugin_demo", {"plugin_pd": f"{user_module}:Declared"})
    monkeypatch.syspath_prepend(str(site))
    clear_controller_cache()
    assert controller_names() == [*CONTROLLERS, "plugin_pd"]
    entry = resolve_controller("plugin_pd")
    assert entry.name == "plugin_pd" and entry.label == "Mine"
    assert make_controller("plugin_pd", kp=321.0).parameters.kp == 321.0
    with pytest.raises(ValueError, match="two controllers named 'plugin_pd'"):
        register_controller("plugin_pd", entry.build)


def test_entry_points_that_clash_are_refused(user_module, tmp_path, monkeypatch):
    site = tmp_path / "site"
    _distribution(site, "gsp_plugin_one", {"twin": f"{user_module}:MyController"})
    _distribution(site, "gsp_plugin_two", {"twin": f"{user_module}:Zero"})
    monkeypatch.syspath_prepend(str(site))
    clear_controller_cache()
    with pytest.raises(ValueError, match="two controllers named 'twin': entry point twin"):
        resolve_controller("twin")


def test_an_entry_point_cannot_take_a_shipped_name(user_module, tmp_path, monkeypatch):
    site = tmp_path / "site"
    _distribution(site, "gsp_plugin_pd", {"pd": f"{user_module}:MyController"})
    monkeypatch.syspath_prepend(str(site))
    clear_controller_cache()
    with pytest.raises(ValueError, match="two controllers named 'pd': the shipped one and "
                       "entry point pd .* of gsp_plugin_pd 1.0"):
        resolve_controller("pd")


def test_an_entry_point_that_does_not_load_is_refused(tmp_path, monkeypatch):
    site = tmp_path / "site"
    _distribution(site, "gsp_plugin_gone", {"gone": "gsp_no_such_module_43:Thing"})
    monkeypatch.syspath_prepend(str(site))
    clear_controller_cache()
    assert "gone" in controller_names()  # listed without importing it
    with pytest.raises(ValueError, match="'gone' .* does not load: ModuleNotFoundError"):
        resolve_controller("gone")


def test_adding_controllers_leaves_the_paper_five(user_module, tmp_path, monkeypatch):
    import importlib

    from gsp_drake.paper import cases

    before = tuple(PAPER_CONTROLLERS)
    register_controller("extra_one", importlib.import_module(user_module).Zero)
    _distribution(tmp_path / "site", "gsp_plugin_extra", {"extra_two": f"{user_module}:Zero"})
    monkeypatch.syspath_prepend(str(tmp_path / "site"))
    clear_controller_cache()
    assert {"extra_one", "extra_two"} <= set(controller_names())
    assert PAPER_CONTROLLERS == before == ("pd", "adaptive_pid", "linear_smc",
                                           "finite_time_smc", "finite_time_smc_sat")
    # What reproduce runs: every controller of Case 1, recorded, then an interrupt.
    one_run, calls = cases.run_scenario(_short_lift(0.05), "pd"), []

    def recorded(scenario, controller, **options):
        if scenario != "vertical_lift":
            raise KeyboardInterrupt
        calls.append(controller)
        return one_run

    monkeypatch.setattr(cases, "run_scenario", recorded)
    assert main(["reproduce", "--out", str(tmp_path / "out")]) == 130
    assert calls == list(PAPER_CONTROLLERS)
