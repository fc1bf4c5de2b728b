"""Closed-loop speed: the proposed controller with the FK estimator and the dynamics model in
the loop against PD without FK, on Case 2 (2 s at 1 ms), medians of several runs in one process
(one Diagram per controller, rebuilt contexts per run).

    python scripts/closed_loop_benchmark.py [--repeats 5]
"""

import argparse
import time

import numpy as np
from pydrake.systems.analysis import Simulator

from gsp_drake.model import make_plant
from gsp_drake.simulation import build_closed_loop, load_scenario, simulate


def plant_alone(duration):
    """AdvanceTo of the bare plant holding its static-equilibrium forces: the floor."""
    builder, gsp = make_plant()
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant_context = gsp.plant.GetMyMutableContextFromRoot(context)
    gsp.assemble(plant_context, gsp.geometry.home_position, gsp.geometry.home_quaternion)
    gsp.plant.get_actuation_input_port().FixValue(plant_context,
                                                  gsp.static_equilibrium_forces(plant_context))
    simulator = Simulator(diagram, context)
    simulator.Initialize()
    start = time.perf_counter()
    simulator.AdvanceTo(duration)
    return time.perf_counter() - start


def main():
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--scenario", default="complex_trajectory")
    args = parser.parse_args()
    scenario = load_scenario(args.scenario)
    walls = {"plant_alone": [plant_alone(scenario.duration) for _ in range(args.repeats)]}
    for name in ("pd", "finite_time_smc"):
        loop = build_closed_loop(scenario, name)
        simulate(loop)  # warm-up: compiled kernels, caches
        walls[name] = [simulate(loop).wall_time_s for _ in range(args.repeats)]
    for name, values in walls.items():
        median = float(np.median(values))
        print(f"{name:<16} AdvanceTo median {median:.3f} s for {scenario.duration} s simulated: "
              f"{scenario.duration / median:.2f}x real time (runs: "
              f"{', '.join(f'{v:.3f}' for v in values)})")
    ratio = np.median(walls["finite_time_smc"]) / np.median(walls["pd"])
    print(f"finite_time_smc (FK + model) / pd (no FK): {ratio:.2f}x the wall time")
    floor = scenario.duration / np.median(walls["plant_alone"])
    print(f"the plant alone runs {floor:.2f}x real time here: no closed loop on this machine "
          "can be faster")


if __name__ == "__main__":
    main()
