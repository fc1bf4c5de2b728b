"""The closed loop on Simulator outputs: the paper's shapes that reproduce here, the plumbing,
and the refusals. (Shapes that do not reproduce are documented in the README, not asserted.)"""

import numpy as np
import pytest

from gsp_drake.cli import main
from gsp_drake.control import LegController
from gsp_drake.control.registry import make_controller
from gsp_drake.errors import ControllerFailure
from gsp_drake.metrics import run_metrics
from gsp_drake.paper.cases import run_case
from gsp_drake.paper.names import PAPER_CONTROLLERS
from gsp_drake.simulation import build_closed_loop, simulate
from gsp_drake.simulation.scenarios import load_scenario, scenario_names
from gsp_drake.stack.estimator import FkEstimator

ALL = PAPER_CONTROLLERS


@pytest.fixture(scope="module")
def complex_runs():
    return {name: run_case("complex_trajectory", name) for name in ALL}


@pytest.fixture(scope="module")
def disturbance_runs():
    return {name: run_case("disturbance_step", name)
            for name in ("pd", "adaptive_pid", "linear_smc")}


def _avg(metrics):
    return float(np.mean(metrics["average_tracking_error_m"]))


def _convergence(metrics):
    return float(np.median([c if c is not None else 2000
                            for c in metrics["convergence_time_steps"]]))


def test_runs_are_physical(complex_runs):
    for name, (metrics, signals) in complex_runs.items():
        assert metrics["simulated_time_s"] == pytest.approx(2.0)
        assert signals["leg_forces"].shape == (2001, 6)
        assert np.all(np.isfinite(signals["leg_forces"]))
        assert metrics["max_loop_closure_violation_m"] < 1e-5, name
        if name.startswith("finite_time"):
            assert metrics["max_fk_position_error_m"] < 1e-5
            assert metrics["fk_iterations_median"] <= 2  # warm start in the loop
        else:
            assert metrics["max_fk_position_error_m"] is None  # no FK in a model-free loop


def test_sliding_modes_track_ten_times_closer_than_pd_and_apid(complex_runs):
    worst_classic = min(_avg(complex_runs["pd"][0]), _avg(complex_runs["adaptive_pid"][0]))
    assert worst_classic > 1e-3  # PD without gravity compensation: millimetres
    for name in ("linear_smc", "finite_time_smc", "finite_time_smc_sat"):
        assert _avg(complex_runs[name][0]) < worst_classic / 10, name


def test_pd_and_apid_converge_first(complex_runs):
    fastest_smc = min(_convergence(complex_runs[n][0]) for n in ("linear_smc",
                                                                  "finite_time_smc"))
    for name in ("pd", "adaptive_pid"):
        assert _convergence(complex_runs[name][0]) < fastest_smc, name


def test_lsm_effort_is_its_switching_gain_squared(complex_runs):
    # The paper's LSM effort (~1.8e3 N² s a leg over 2 s) is k3² · 2 s: ours too.
    effort = np.array(complex_runs["linear_smc"][0]["control_effort_N2s"])
    np.testing.assert_allclose(effort, 30.0 ** 2 * 2.0, rtol=0.05)


def test_adaptive_pid_gains_adapt(complex_runs):
    # Against the same controller with its adaptation switched off (every rate zero, the same
    # initial gains): the same first step, then forces that differ as the gains move, and
    # the gains of the adaptive run above their start. (How little it adapts in Case 2: the
    # forces differ by at most ~0.1 N, the tracking by ~0.05 %: the gradient rule's rates
    # against millimetre errors. Each leg still tracks a little closer.)
    metrics, signals = complex_runs["adaptive_pid"]
    frozen_metrics, fixed = run_metrics(simulate(build_closed_loop(
        load_scenario("complex_trajectory"), make_controller(
            "adaptive_pid", gamma_p=0.0, gamma_i=0.0, gamma_d=0.0))))
    np.testing.assert_array_equal(signals["leg_forces"][0], fixed["leg_forces"][0])
    assert np.abs(signals["leg_forces"] - fixed["leg_forces"]).max() > 0.05
    assert np.all(np.array(metrics["average_tracking_error_m"]) <
                  np.array(frozen_metrics["average_tracking_error_m"]))
    adaptive = build_closed_loop(load_scenario("complex_trajectory"), "adaptive_pid")
    context = adaptive.default_context()
    simulate(adaptive, context)
    x = adaptive.controller.GetMyContextFromRoot(context).get_discrete_state_vector().get_value()
    p = adaptive.controller.parameters
    assert np.all(x[6:12] > p.kp) and np.all(x[18:] != p.kd)  # K_p grows as e1^2 does


def test_pd_and_apid_degrade_under_the_step_lsm_does_not(complex_runs, disturbance_runs):
    for name in ("pd", "adaptive_pid"):
        assert _avg(disturbance_runs[name][0]) > 2 * _avg(complex_runs[name][0]), name
    assert _avg(disturbance_runs["linear_smc"][0]) < 1e-3
    _, signals = disturbance_runs["pd"]
    before, after = signals["disturbance"][999], signals["disturbance"][1001]
    np.testing.assert_allclose(before, [0, 0, 0, 0, 0, 10])
    np.testing.assert_allclose(after, [0, 0, 10, 0, 0, 100])


class _NanAfter(LegController):
    """A user's controller: PD until t = 0.05 s, then NaN."""

    uses_model = False

    def forces(self, context, e1, e2):
        f = -500.0 * e1 - 10.0 * e2
        return f if context.get_time() < 0.05 else f * np.nan


def test_a_users_controller_swaps_in_and_a_nan_force_from_finite_inputs_is_its_failure():
    """NaN forces from finite leg errors: the controller failed (a bug of its law), not the
    loop (tests/test_controller_failure.py has the rest; a NaN reading passed through is a
    divergence: tests/test_faults.py)."""
    loop = build_closed_loop(load_scenario("vertical_lift"), _NanAfter())
    with pytest.raises(ControllerFailure, match=r"^controller '_NanAfter' failed at status 50 "
                       r"\(t = 0.05 s\): returned non-finite forces \[nan, ") as failed:
        simulate(loop)
    assert failed.value.step == 50 and failed.value.t == pytest.approx(0.05)


def test_fk_estimator_modes_agree_and_unreachable_lengths_stop(geometry, poses):
    from gsp_drake.kinematics import dual_quaternion, inverse_kinematics

    p, q = poses
    warm = FkEstimator(geometry, period=1e-3, mode="warm")
    cold = FkEstimator(geometry, period=1e-3, mode="svr")
    contexts = [warm.CreateDefaultContext(), cold.CreateDefaultContext()]
    track = p[0] + np.linspace(0, 1, 50)[:, None] * np.array([1e-3, -5e-4, 2e-4])
    for k in range(50):
        r = inverse_kinematics(geometry, track[k], q[0])
        out = []
        for system, context in zip((warm, cold), contexts):
            system.leg_lengths_input.FixValue(context, r)
            # One step of the estimator: its periodic update solves and holds the solution.
            context.SetDiscreteState(system.EvalUniquePeriodicDiscreteUpdate(context))
            out.append((system.pose_estimate_output.Eval(context),
                        system.fk_status_output.Eval(context)))
        np.testing.assert_allclose(out[0][0][:3], track[k], atol=1e-10)
        np.testing.assert_allclose(out[0][0], out[1][0], atol=1e-10)
        assert out[0][1][0] == 1.0 and out[0][1][2] <= 1e-10
        if k > 0:
            assert out[0][1][1] <= 2  # warm started from the held solution
            assert out[1][1][1] >= out[0][1][1]  # the SVR guess is farther than the warm one
        # The warm start is the estimator's discrete state: the held solution.
        expected = dual_quaternion(track[k], q[0])
        expected *= np.sign(expected[0])
        stored = contexts[0].get_discrete_state(2).CopyToVector()
        np.testing.assert_allclose(stored, expected, atol=1e-9)
    warm.leg_lengths_input.FixValue(contexts[0], np.array([0.2, 3.0, 0.2, 3.0, 0.2, 3.0]))
    with pytest.raises(RuntimeError, match="no pose for the measured leg lengths"):
        warm.EvalUniquePeriodicDiscreteUpdate(contexts[0])


def test_the_estimate_is_the_pose_of_the_same_steps_leg_lengths():
    """No delay in the loop: at every logged step the held estimate is FK of the leg lengths
    of that step (the discrete plant advances before the estimator's update)."""
    from gsp_drake.kinematics import inverse_kinematics

    scenario = load_scenario("complex_trajectory")
    scenario.duration = 0.3
    loop = build_closed_loop(scenario, "finite_time_smc")
    s = simulate(loop).signals
    r_of_estimate = inverse_kinematics(loop.geometry, s["pose_estimate"][:, :3],
                                       s["pose_estimate"][:, 3:])
    np.testing.assert_allclose(r_of_estimate, s["leg_lengths"], atol=1e-9)
    assert np.abs(np.diff(s["leg_lengths"], axis=0)).max() > 1e-5  # a delay would show


def test_scenarios_load_and_bad_ones_are_refused(tmp_path):
    assert scenario_names() == ["complex_trajectory", "disturbance_step", "vertical_lift"]
    for name in scenario_names():
        assert load_scenario(name).duration == 2.0
    with pytest.raises(ValueError, match="unknown scenario"):
        load_scenario("hover")
    bad = tmp_path / "bad.yaml"
    bad.write_text("duration: 2.0\nwind: 3\n")
    with pytest.raises(ValueError, match="malformed scenario file"):
        load_scenario(bad)
    bad.write_text("duration: -1.0\n")
    with pytest.raises(ValueError, match=r"bad.yaml: scenario bad: duration = -1.0: must be > 0"):
        load_scenario(bad)
    bad.write_text("trajectory:\n  x:\n    - {kind: square, amplitude: 0.1}\n")
    with pytest.raises(ValueError, match=r"trajectory.x\[0\]: kind"):
        load_scenario(bad)
    bad.write_text("disturbance:\n  force: [0, 0]\n")
    with pytest.raises(ValueError, match=r"disturbance.force = \[0.0, 0.0\]: must be 3"):
        load_scenario(bad)
    bad.write_text("trajectory:\n  z:\n    - {kind: ramp, amplitude: 0.5, start: 0.5, "
                   "duration: 1.0}\n")
    with pytest.raises(ValueError, match="leave the stroke .* at t = 1.0"):
        build_closed_loop(load_scenario(bad), "pd")


def test_cli_refuses_bad_names_before_running(tmp_path, capsys):
    assert main(["simulate", "--scenario", "hover", "--controller", "pd",
                 "--out", str(tmp_path)]) == 2
    assert "unknown scenario" in capsys.readouterr().err
    assert main(["simulate", "--scenario", "vertical_lift", "--controller", "mpc",
                 "--out", str(tmp_path)]) == 2
    assert "unknown controller 'mpc': choose one of" in capsys.readouterr().err
    assert not any(tmp_path.iterdir())


def test_cli_simulate_writes_metrics_signals_and_plot(tmp_path):
    assert main(["simulate", "--scenario", "vertical_lift", "--controller", "linear_smc",
                 "--out", str(tmp_path)]) == 0
    stem = tmp_path / "vertical_lift_linear_smc"
    import json

    metrics = json.loads(stem.with_suffix(".json").read_text())
    assert len(metrics["average_tracking_error_m"]) == 6
    with np.load(stem.with_suffix(".npz"), allow_pickle=False) as data:
        assert data["leg_forces"].shape == (2001, 6)
    assert stem.with_suffix(".png").stat().st_size > 10_000


@pytest.mark.slow
def test_reproduce_writes_metrics_tables_and_figures(tmp_path):
    import json

    assert main(["reproduce", "--out", str(tmp_path), "--fk-points", "40"]) == 0
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert set(metrics) == {"vertical_lift", "complex_trajectory", "disturbance_step"}
    for case in metrics.values():
        assert set(case) == set(ALL)
        for row in case.values():
            for key in ("average_tracking_error_m", "convergence_time_steps",
                        "control_effort_N2s", "force_total_variation_N",
                        "peak_tracking_error_final_1s_m"):
                assert len(row[key]) == 6
            for key in ("max_loop_closure_violation_m", "max_fk_position_error_m",
                        "sim_wall_time_s", "simulated_time_s"):
                assert key in row
    table = (tmp_path / "tables.md").read_text()
    assert "| Prop SM |" in table and "0.0105" in table  # ours beside the paper's
    assert (tmp_path / "tables.csv").read_text().count("paper") == 12
    for k in range(5, 15):
        (figure,) = tmp_path.glob(f"fig{k:02d}_*.png")
        _assert_drawn(figure)
    _assert_drawn(tmp_path / "fk_study.png")
    assert (tmp_path / "fk_study.json").exists()


def _assert_drawn(path):
    """A figure with drawn content: a real image, mostly not background, in several colours
    (a curve per controller), not a blank or single-colour canvas."""
    import matplotlib.image

    pixels = matplotlib.image.imread(path)[..., :3]
    assert pixels.shape[0] > 300 and pixels.shape[1] > 600, path.name
    ink = np.any(pixels < 0.9, axis=-1)
    assert ink.mean() > 0.03, f"{path.name} is almost blank"
    colours = {tuple(c) for c in np.round(pixels[ink] * 8).astype(int)[::7]}
    assert len(colours) >= 6, f"{path.name} has {len(colours)} colours"


def test_a_model_based_controller_needs_the_estimator():
    with pytest.raises(ValueError, match="needs the FK estimator"):
        build_closed_loop(load_scenario("vertical_lift"), "finite_time_smc", with_estimator=False)
    loop = build_closed_loop(load_scenario("vertical_lift"), "pd", with_estimator=True)
    assert "pose_estimate" in loop.loggers


def test_an_open_loop_chain_stops_the_run():
    from pydrake.math import RigidTransform

    loop = build_closed_loop(load_scenario("vertical_lift"), "pd")
    context = loop.default_context()
    gsp = loop.gsp
    pc = gsp.plant.GetMyMutableContextFromRoot(context)
    gsp.plant.SetFreeBodyPose(pc, gsp.platform,
                              RigidTransform(gsp.geometry.home_position + [0.0, 0.0, 0.01]))
    run = simulate(loop, context)
    assert run.status == "diverged" and run.failure.signal == "loop_closure_gaps"
    assert "loop-closure gap reached" in str(run.failure) and run.failure.time == 0.0
