"""What waiting between statuses costs the controller's own work: ``ControllerNode.handle``
(decode, the stack's step, encode, publish over memq) on Case 2's recorded encoder readings,
in one process, with nothing else running, after each way of waiting 0.9 ms (as a 1 kHz
controller waits for its next status): none (back to back), a Python spin on the clock,
``select`` on an idle socket (what ``control --busy-wait`` does between reads), and
``time.sleep``. The ways are interleaved over ``--rounds`` rounds, so a change in the host's
pace hits each alike; medians per way.

    python scripts/wait_slowdown.py [--controller finite_time_smc] [--statuses 1500]

On this shared VM the work ran 1.1-1.9 times slower after busy-waiting and 1.5-2.9 times
after sleeping than back to back (runs of one session): part of the gap between the
controller's real-time latency and its back-to-back compute (docs/guides/lcm.md).
"""

import argparse
import os
import select
import socket
import statistics
import time

import numpy as np
from pydrake.lcm import DrakeLcm

from gsp_drake.control.registry import make_controller
from gsp_drake.hardware.bus import Bus
from gsp_drake.hardware.controller_program import ControllerNode
from gsp_drake.lcmtypes import lcmt_gsp_status
from gsp_drake.simulation.closed_loop import build_closed_loop, simulate
from gsp_drake.simulation.scenarios import load_scenario

WAIT_S = 0.9e-3


def _waits(idle):
    now = time.perf_counter

    def none():
        pass

    def spin():
        end = now() + WAIT_S
        while now() < end:
            pass

    def select_idle():
        end = now() + WAIT_S
        while now() < end:
            select.select([idle], [], [], 0)

    def sleep():
        time.sleep(WAIT_S)

    def yield_cpu():
        end = now() + WAIT_S
        while now() < end:
            os.sched_yield()

    return {"back to back": none, "Python spin": spin, "select on an idle socket": select_idle,
            "sched_yield spin": yield_cpu, "time.sleep": sleep}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--controller", default="finite_time_smc")
    parser.add_argument("--statuses", type=int, default=1500,
                        help="statuses per way and round (Case 2 lasts long enough for them)")
    parser.add_argument("--rounds", type=int, default=3)
    args = parser.parse_args(argv)
    duration = (args.statuses * len(_waits(None)) * args.rounds + 10) * 1e-3
    scenario = load_scenario("complex_trajectory").with_overrides(duration=round(duration, 3))
    recorded = simulate(build_closed_loop(scenario, make_controller(args.controller))).signals
    node = ControllerNode(scenario, make_controller(args.controller),
                          lcm=Bus(drake_lcm=DrakeLcm("memq://")), realtime=False)
    idle = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    idle.bind(("127.0.0.1", 0))
    waits = _waits(idle)
    times = {name: [] for name in waits}
    k = 0
    for _ in range(args.rounds):
        for name, wait in waits.items():
            for _ in range(args.statuses):
                message = lcmt_gsp_status()
                message.utime, message.sequence = k * 1000, k
                message.leg_lengths = list(recorded["leg_lengths"][k])
                message.leg_velocities = list(recorded["leg_velocities"][k])
                message.drive_currents = [0.0] * 6
                message.auth = bytes(32)  # no key: an in-process bus
                data = message.encode()
                wait()
                start = time.perf_counter()
                node.handle(data, start)
                times[name].append(time.perf_counter() - start)
                k += 1
    base = statistics.median(times["back to back"][100:])
    print(f"{args.controller}: ControllerNode.handle after each way of waiting "
          f"{WAIT_S * 1e3:g} ms ({args.rounds} rounds x {args.statuses} statuses)\n")
    print("| waiting | median (us) | p99 (us) | / back to back |")
    print("|---|---|---|---|")
    for name, values in times.items():
        values = np.array(values[100:])
        print(f"| {name} | {np.median(values) * 1e6:.0f} | "
              f"{np.percentile(values, 99) * 1e6:.0f} | {np.median(values) / base:.2f} |")


if __name__ == "__main__":
    main()
