"""The architecture change kept the numbers: every closed-loop run of ``gsp-drake reproduce``
against the metrics stored from before it (tests/data/reference_metrics.json, made on main
3bf0e37)."""

import json
from pathlib import Path

import numpy as np
import pytest

from gsp_drake.paper.cases import run_case
from gsp_drake.paper.names import CASES, PAPER_CONTROLLERS

REFERENCE = json.loads((Path(__file__).parent / "data" / "reference_metrics.json").read_text())
SMOOTH = {"pd", "adaptive_pid"}
# What the same code gives on other CPUs: numpy's OpenBLAS picks its kernels by CPU, and the
# sums they make round differently. Measured here by forcing its kernels
# (OPENBLAS_CORETYPE=Prescott / Haswell / SkylakeX; an AMD EPYC takes the Haswell ones) on
# every run below: per-leg metrics of the smooth controllers move by up to 1.3e-8 relative
# (adaptive PID's force variation in vertical_lift; a fresh install on an EPYC saw the same
# 1.3e-8), the sliding-mode ones' by up to 2.5e-9, the loop-closure violations by up to
# 1.5e-9, and every other figure by less (numba's CPU target, NUMBA_CPU_NAME=generic, and its
# optimisation level, NUMBA_OPT=0, changed no bit). Hence 1e-6 relative for the smooth
# controllers' per-leg metrics and every loop-closure violation (75x the worst spread), 1 %
# for the sliding-mode ones (chattering amplifies round-off). The saturation variant (δ =
# 1e-6: a linear gain of 5e7 near the surface) amplifies it without bound: on the old code
# itself a 1e-15 relative change of the mass scale moved its per-leg average error by up to
# 12 % and its six-leg mean by 5.6 %; the compiled leg-space model (equal to the control
# plant's to 3e-15) moves them by up to 21 % and 8.8 %, and Haswell's kernels its
# loop-closure violation by 9 %. It is compared on six-leg means to 15 % and per leg (and on
# its violation) to 30 %: a test of the same behaviour, not of the same round-off. Runs in
# one process are compared bit for bit elsewhere (tests/test_over_lcm.py,
# tests/test_diagram_context.py).
PER_LEG = ("average_tracking_error_m", "control_effort_N2s", "force_total_variation_N",
           "peak_tracking_error_final_1s_m")


def _tolerance(name):
    return 1e-6 if name in SMOOTH else 1e-2


@pytest.mark.slow
@pytest.mark.parametrize("case", CASES)
@pytest.mark.parametrize("name", PAPER_CONTROLLERS)
def test_metrics_match_the_reference(case, name):
    metrics, _ = run_case(case, name)
    reference = REFERENCE["metrics"][case][name]
    for key in PER_LEG:
        ours, theirs = np.array(metrics[key]), np.array(reference[key])
        if name == "finite_time_smc_sat":
            np.testing.assert_allclose(ours.mean(), theirs.mean(), rtol=0.15, err_msg=key)
            np.testing.assert_allclose(ours, theirs, rtol=0.30, err_msg=key)
        else:
            np.testing.assert_allclose(ours, theirs, rtol=_tolerance(name), err_msg=key)
    if name in SMOOTH:
        assert metrics["convergence_time_steps"] == reference["convergence_time_steps"]
    np.testing.assert_allclose(metrics["max_loop_closure_violation_m"],
                               reference["max_loop_closure_violation_m"],
                               rtol=0.30 if name == "finite_time_smc_sat" else 1e-6)
    assert (metrics["max_fk_position_error_m"] is None) == \
        (reference["max_fk_position_error_m"] is None)
    assert metrics["simulated_time_s"] == reference["simulated_time_s"]
