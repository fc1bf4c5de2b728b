"""A user's controller that fails is one line, not a traceback: its ``forces`` raising or
giving anything but six finite numbers is a ``ControllerFailure`` naming the controller, the
status and the time (``gsp-drake simulate``: exit 1), its ``__init__`` raising a refusal
(exit 2). The controllers are in tests/failing_controllers.py: PD until status 20."""

import pickle

import numpy as np
import pytest

from gsp_drake.cli import main
from gsp_drake.control.registry import make_controller
from gsp_drake.errors import ControllerFailure
from gsp_drake.simulation import build_closed_loop, load_scenario, simulate
from tests import failing_controllers

MODULE = failing_controllers.__name__  # tests.failing_controllers
SHORT = "{duration: 0.05}"


def _simulate(tmp_path, capsys, name, *extra, scenario_text=SHORT):
    status = main(["simulate", "--scenario", "vertical_lift", "--scenario-text", scenario_text,
                   "--controller", f"{MODULE}:{name}", "--out", str(tmp_path), *extra])
    err = capsys.readouterr().err
    assert "Traceback" not in err
    return status, err.splitlines()


@pytest.mark.parametrize("name, problem", [
    ("Raises", "ValueError: boom"),
    ("ThreeForces", "returned 3 forces, expected 6"),
    ("NonFinite", "returned non-finite forces [6.0132, 6.0132, nan, 6.01336, inf, 6.01298]"),
    ("ReturnsNone", "returned None, expected 6 forces (numbers)"),
    ("Text", "returned ['a', 'b', 'c', 'd', 'e', 'f'], expected 6 forces (numbers)"),
    ("Column", "returned forces of shape (6, 1), expected 6"),
    ("BrokenUpdate", "in its update: ZeroDivisionError: division by zero"),
])
def test_a_controller_that_fails_while_running_is_one_line_and_exit_1(tmp_path, capsys, name,
                                                                      problem):
    status, lines = _simulate(tmp_path, capsys, name)
    assert status == 1
    assert lines == [f"gsp-drake: controller '{MODULE}:{name}' failed at status 20 "
                     f"(t = 0.02 s): {problem}"]


def test_over_lcm_the_same_line(tmp_path, capsys):
    """The controller program's node answering status 70 (past its 50 warm-up steps); the
    link may add what it did about it (e.g. ": sent hold")."""
    status, lines = _simulate(tmp_path, capsys, "RaisesLate", "--over-lcm",
                              scenario_text="{duration: 0.1}")
    assert status == 1 and len(lines) == 1
    assert lines[0].startswith(f"gsp-drake: controller '{MODULE}:RaisesLate' failed at status "
                               "70 (t = 0.07 s): ValueError: boom")


def test_a_controller_whose_init_raises_is_refused_in_one_line_and_exit_2(tmp_path, capsys):
    status, lines = _simulate(tmp_path, capsys, "BrokenInit")
    assert status == 2
    assert lines == [f"gsp-drake: error: controller '{MODULE}:BrokenInit' failed to build: "
                     "RuntimeError: no gains"]
    with pytest.raises(ValueError, match="failed to build: RuntimeError: no gains") as refused:
        make_controller(f"{MODULE}:BrokenInit")
    assert isinstance(refused.value.__cause__, RuntimeError)  # the traceback, for a debugger


def test_six_finite_numbers_in_a_list_are_accepted(tmp_path, capsys):
    status, lines = _simulate(tmp_path, capsys, "ListOfSix")
    assert status == 0 and lines == []


def test_a_nan_reading_passed_through_is_still_the_runs_divergence(tmp_path, capsys):
    """A dropped sensor's NaN reaches the law, whose forces are NaN: the loop diverged (as
    for the shipped controllers), the controller did not fail."""
    status, lines = _simulate(tmp_path, capsys, "Pd", scenario_text=(
        "{duration: 0.05, faults: {dropped_leg: 1, dropped_time: 0.01}}"))
    assert status == 1 and len(lines) == 1
    assert lines[0].startswith("gsp-drake: the run diverged at t = 0.0100 s (leg_forces): Pd: "
                               "the controller's leg_forces are not finite")


def test_the_failure_carries_its_fields_and_pickles():
    loop = build_closed_loop(load_scenario("vertical_lift", overlay=SHORT),
                             f"{MODULE}:ThreeForces")
    with pytest.raises(ControllerFailure) as failed:
        simulate(loop)
    error = failed.value
    assert (error.controller, error.step, error.t) == (f"{MODULE}:ThreeForces", 20,
                                                       pytest.approx(0.02))
    assert error.problem == "returned 3 forces, expected 6"
    copy = pickle.loads(pickle.dumps(error))  # a Dask worker sends it back
    assert str(copy) == str(error) and (copy.controller, copy.step) == (error.controller, 20)


def test_outside_a_loop_the_failure_names_the_time_and_the_class():
    """A controller evaluated on its own (no loop time step): no status index."""
    controller = failing_controllers.Raises()
    context = controller.CreateDefaultContext()
    for port in (controller.leg_lengths_input, controller.leg_velocities_input,
                 controller.desired_leg_lengths_input, controller.desired_leg_velocities_input,
                 controller.desired_leg_accelerations_input):
        port.FixValue(context, np.zeros(6))
    context.SetTime(0.5)
    with pytest.raises(ControllerFailure, match=r"^controller 'Raises' failed at t = 0.5 s: "
                       "ValueError: boom$"):
        controller.leg_forces_output.Eval(context)
