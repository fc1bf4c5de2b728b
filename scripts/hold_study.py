"""What the station's hold does when its controller goes silent mid-run: Case 2 with the
proposed controller over LCM in one process (memq, lockstep: deterministic), the controller
stopping at several times. For each: the platform's speed then, how far it coasted under the
last command until the hold began (command_expire later, by spec), and how far it moved from
where the hold began, at most and at the end.

    python scripts/hold_study.py [--duration 2.0]
"""

import argparse

import numpy as np

from gsp_drake.control.registry import make_controller
from gsp_drake.hardware.gate import LINK_STATUS
from gsp_drake.hardware.over_lcm import simulate_over_lcm
from gsp_drake.lcmtypes import lcmt_gsp_status
from gsp_drake.metrics import run_metrics
from gsp_drake.simulation.scenarios import load_scenario


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--duration", type=float, default=2.0)
    parser.add_argument("--controller", default="finite_time_smc")
    parser.add_argument("--scenario-text", default="{}", metavar="YAML",
                        help="written over Case 2, e.g. '{hardware: {hold_frequency: 150}}'")
    args = parser.parse_args(argv)
    scenario = load_scenario("complex_trajectory", overlay=args.scenario_text).with_overrides(
        duration=args.duration)
    h = scenario.time_step
    print(f"Case 2, {args.controller}, command_expire {scenario.hardware.command_expire * 1e3:g}"
          f" ms, hold PID w = {scenario.hardware.hold_frequency:g} rad/s, "
          f"zeta = {scenario.hardware.hold_damping_ratio:g}, "
          f"w_i = {scenario.hardware.hold_integral:g} 1/s\n")
    print("| silent from (s) | speed then (m/s) | coasted until the hold (mm) | "
          "from the hold's start: max (mm) | at the end (mm) | from the silence: max (mm) |")
    print("|---|---|---|---|---|---|")
    for quiet in np.arange(0.3, args.duration - 0.4, 0.4):
        k0 = int(round(quiet / h))
        run = simulate_over_lcm(scenario, make_controller(args.controller),
                                before_answer=lambda k, lcm, k0=k0: k < k0)
        _, signals = run_metrics(run.run)
        p = signals["true_position"]
        bits = signals["link_status"][:, LINK_STATUS.index("fault_bits")].astype(int)
        hold = np.flatnonzero(bits & lcmt_gsp_status.FAULT_COMMAND_EXPIRED)[0]
        speed = np.linalg.norm(p[k0] - p[k0 - 1]) / h
        from_hold = np.linalg.norm(p[hold:] - p[hold], axis=1)
        from_quiet = np.linalg.norm(p[k0:] - p[k0], axis=1)
        print(f"| {quiet:.1f} | {speed:.3f} | {np.linalg.norm(p[hold] - p[k0]) * 1e3:.2f} | "
              f"{from_hold.max() * 1e3:.2f} | {from_hold[-1] * 1e3:.2f} | "
              f"{from_quiet.max() * 1e3:.2f} |")


if __name__ == "__main__":
    main()
