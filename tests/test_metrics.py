"""``tracking_metrics`` on hand-made signals with hand-computed values (its convergence
definition fills a column of the paper's Table 2); the scorecard metrics' table refuses a bad
row, and names its metrics."""

import numpy as np
import pytest

from gsp_drake.metrics import METRICS, ScorecardMetric, scorecard_metric, tracking_metrics


def test_average_effort_variation_and_peak():
    h = 0.01
    time = np.arange(0.0, 2.0 + h / 2, h)  # 201 samples, final 1 s = the last 100
    e1 = np.zeros((201, 6))
    e1[:, 0] = np.where(time < 1.0, 0.5, -0.2)  # final window: |e1| = 0.2
    e1[-1, 0] = 0.8  # one peak in it
    e1[:, 1] = np.linspace(-1.0, 1.0, 201)
    forces = np.zeros((201, 6))
    forces[:, 2] = 3.0
    forces[::2, 3] = 1.0  # 1, 0, 1, 0, ...: 200 jumps of 1 N
    m = tracking_metrics(time, e1, forces, h, convergence_run=10)
    final = slice(101, 201)
    assert m["average_tracking_error_m"][0] == pytest.approx((99 * 0.2 + 0.8) / 100)
    assert m["average_tracking_error_m"][1] == pytest.approx(np.abs(e1[final, 1]).mean())
    assert m["peak_tracking_error_final_1s_m"][0] == 0.8
    assert m["control_effort_N2s"][2] == pytest.approx(201 * 9.0 * h)
    assert m["control_effort_N2s"][3] == pytest.approx(101 * 1.0 * h)
    assert m["force_total_variation_N"][3] == pytest.approx(200.0)
    assert m["force_total_variation_N"][2] == 0.0


def test_convergence_is_the_first_step_of_a_long_enough_run_below_twice_the_average():
    h = 1e-3
    n = 2001
    time = np.arange(n) * h
    e1 = np.full((n, 6), 1e-3)  # every leg's final average is 1e-3, threshold 2e-3
    e1[:300, 0] = 1.0  # leg 1: above until step 300, then below for good
    e1[:300, 1] = 1.0
    e1[350:420, 1] = 1.0  # leg 2: a 50-step dip below (< 100) then above again until 420
    e1[:, 2] = 1e-3
    e1[::150, 2] = 5e-3  # leg 3: a spike every 150 steps, runs of 149 below: from step 1
    e1[:, 3] = 1e-3
    e1[::50, 3] = 5e-3  # leg 4: runs of 49 steps only -> never converges
    m = tracking_metrics(time, e1, np.zeros((n, 6)), h)
    steps = m["convergence_time_steps"]
    assert steps[0] == 300
    assert steps[1] == 420
    assert steps[2] == 1
    assert steps[3] is None
    assert steps[4] == 0 and steps[5] == 0  # below from the start
    # The threshold really is twice the leg's own final average: leg 4's average includes
    # its spikes, (49 * 1e-3 + 5e-3) / 50 over the final second.
    assert m["average_tracking_error_m"][3] == pytest.approx((980 * 1e-3 + 20 * 5e-3) / 1000)


def test_design_margins_of_a_run():
    """The margins a designer checks, on a Simulator run: the stroke margin equals the logged
    leg lengths' distance to the limits, the joint deflections are zero at home and grow with
    the motion, the condition number is the one at the logged poses."""
    from gsp_drake.metrics import design_margins, run_metrics
    from gsp_drake.simulation import build_closed_loop, load_scenario, simulate

    scenario = load_scenario("complex_trajectory")
    scenario.duration = 0.5
    run = simulate(build_closed_loop(scenario, "linear_smc"))
    metrics, s = run_metrics(run)
    m = metrics["margins"]
    r = s["leg_lengths"]
    low, high = run.loop.gsp.geometry.stroke_limits
    np.testing.assert_allclose(m["min_stroke_margin_m"],
                               np.minimum(r - low, high - r).min(axis=0))
    assert all(0.5 < a < 15 for a in m["max_universal_angle_deg"])
    assert all(0.5 < a < 15 for a in m["max_ball_angle_deg"])
    at_home = design_margins(run.loop.gsp, s["plant_state"][:1], r[:1])
    np.testing.assert_allclose(at_home["max_universal_angle_deg"], 0.0, atol=1e-6)
    np.testing.assert_allclose(at_home["max_ball_angle_deg"], 0.0, atol=1e-6)
    assert 3 < m["max_condition_number"] < 50


def test_a_bad_table_row_is_refused_naming_it():
    with pytest.raises(ValueError, match="'case2_error_s': a metric in m is named ..._m"):
        ScorecardMetric("case2_error_s", "m", "case2")
    with pytest.raises(ValueError, match="'failed_runs': a count of failed runs is not "
                                         "tunable"):
        ScorecardMetric("failed_runs", "runs", kind="failed")
    with pytest.raises(ValueError, match="'x_share': below is given for a share"):
        ScorecardMetric("x_share", "share", "robustness", kind="share")
    with pytest.raises(ValueError, match="unit 'mm' is not one of"):
        ScorecardMetric("x_mm", "mm", "case2")
    with pytest.raises(ValueError, match="'x_m': a part is given unless"):
        ScorecardMetric("x_m", "m")


def test_a_metric_is_looked_up_by_name_and_a_tuning_one_must_be_tunable():
    assert scorecard_metric("failed_runs") is METRICS[-1]
    assert scorecard_metric("case2_error_m", tunable=True).part == "case2"
    with pytest.raises(ValueError, match=r"^unknown metric 'case2_eror_m' \(metrics: "
                                         r"case2_error_m, .*, failed_runs\)$"):
        scorecard_metric("case2_eror_m")
    with pytest.raises(ValueError, match=r"^metric 'failed_runs' cannot be tuned on "
                                         r"\(tunable metrics: case2_error_m, .*_error_m\)$"):
        scorecard_metric("failed_runs", tunable=True)
    with pytest.raises(ValueError, match="unknown metric '3'"):
        scorecard_metric(3)
