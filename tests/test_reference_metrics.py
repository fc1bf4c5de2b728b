"""The architecture change kept the numbers: every closed-loop run of ``gsp-drake reproduce``
against the metrics stored from before it (tests/data/reference_metrics.json, made on main
3bf0e37)."""

import json
from pathlib import Path

import numpy as np
import pytest

from gsp_drake.control.registry import CONTROLLERS
from gsp_drake.study.cases import run_case
from gsp_drake.study.paper import CASES

REFERENCE = json.loads((Path(__file__).parent / "data" / "reference_metrics.json").read_text())
SMOOTH = {"pd", "adaptive_pid"}
# Per-leg metrics compared leg by leg: to 1e-9 relative for the smooth controllers, 1 % for the
# sliding-mode ones (chattering amplifies round-off; the saturation variant, a linear gain of
# 5e7 near the surface, most: on the old code a 1e-15 relative change of the mass scale moved
# its per-leg average error by up to 12 %).
PER_LEG = ("average_tracking_error_m", "control_effort_N2s", "force_total_variation_N",
           "peak_tracking_error_final_1s_m")


def _tolerance(name):
    return 1e-9 if name in SMOOTH else 1e-2


@pytest.mark.slow
@pytest.mark.parametrize("case", CASES)
@pytest.mark.parametrize("name", list(CONTROLLERS))
def test_metrics_match_the_reference(case, name):
    metrics, _ = run_case(case, name)
    reference = REFERENCE["metrics"][case][name]
    for key in PER_LEG:
        ours, theirs = np.array(metrics[key]), np.array(reference[key])
        np.testing.assert_allclose(ours, theirs, rtol=_tolerance(name), err_msg=key)
    if name in SMOOTH:
        assert metrics["convergence_time_steps"] == reference["convergence_time_steps"]
    np.testing.assert_allclose(metrics["max_loop_closure_violation_m"],
                               reference["max_loop_closure_violation_m"], rtol=1e-6)
    assert (metrics["max_fk_position_error_m"] is None) == \
        (reference["max_fk_position_error_m"] is None)
    assert metrics["simulated_time_s"] == reference["simulated_time_s"]
