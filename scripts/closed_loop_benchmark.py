"""Closed-loop speed against the bare plant, measured in the same process and run (medians):

- the issue's floor: the bare plant holding its static-equilibrium forces (at rest, SAP
  converges in one iteration);
- the true floor of each loop: the bare plant replaying that loop's own logged leg forces
  (the same motion to the last bit, so the same SAP work, and no controller at all);
- PD, the proposed controller with the FK estimator and the model, and a user's Python
  computed-force controller (``LegController`` subclass using the model);

then a per-step cost table of every system of each loop: an instrumented run times each Python
system's callbacks (µs per step, calls per step); the C++ systems (plant, sensors, trajectory
source, loggers) and Drake's own dispatch are the rest.

Then forward kinematics: one ``ForwardKinematics.solve`` (SVR guess + LM, the Python call
included), a batch of 2000, and the first solve in a fresh process (beside the first call of a
trivial cached numba kernel in another fresh process: the floor of any numba code); and, with
``--reproduce``, the wall time of ``gsp-drake reproduce``.

Then motion cueing (``gsp-drake cue``; alone with ``--cueing-only``): the cueing filter's
Diagram advanced alone per step (a manoeuvre's samples through a TrajectorySource, its pose
logged, as ``simulate_cueing`` runs it), its poses turned into desired samples (IK and
differences), and the cue closed loop (the proposed controller tracking the filter's poses)
against the plain closed loop of the scenario, interleaved, medians, same duration.

    python scripts/closed_loop_benchmark.py [--repeats 5] [--scenario complex_trajectory]
                                            [--reproduce] [--cueing-only]
"""

import argparse
import functools
import subprocess
import sys
import tempfile
import time

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from gsp_drake import ForwardKinematics, GspGeometry, inverse_kinematics
from gsp_drake.control import LegController
from gsp_drake.control.base import LegController as _Base
from gsp_drake.kinematics import Workspace, sample_poses
from gsp_drake.model import add_gsp
from gsp_drake.simulation import build_closed_loop, load_scenario, simulate
from gsp_drake.stack.dynamics_model import LegSpaceDynamicsSystem
from gsp_drake.stack.estimator import FkEstimator
from gsp_drake.station.disturbance import PlatformDisturbance
from gsp_drake.station.drives.electric import ElectricLegDrives
from gsp_drake.station.watchdog import LoopClosureWatchdog


class ComputedForce(LegController):
    """A user's controller in plain numpy: f = A0 (r̈_g - kp e1 - kd e2) + B0 ṙ + C0."""

    def forces(self, context, e1, e2):
        model = self.dynamics(context)
        r_ddot_g = self.desired_leg_accelerations_input.Eval(context)
        return model.A @ (r_ddot_g - 400.0 * e1 - 40.0 * e2) + model.B_rdot + model.C


def _advance(diagram, duration, context=None):
    simulator = Simulator(diagram, context) if context is not None else Simulator(diagram)
    simulator.Initialize()
    start = time.perf_counter()
    simulator.AdvanceTo(duration, interruptible=False)
    return time.perf_counter() - start


def bare_plant(loop, forces=None):
    """The loop's simulated plant and disturbance alone: constant static-equilibrium forces,
    or ``forces`` (N, 6) replayed step by step (zero-order hold)."""
    builder = DiagramBuilder()
    gsp = add_gsp(builder, loop.gsp.geometry, time_step=loop.scenario.time_step)
    gsp.set_default_pose(loop.geometry.home_position, loop.geometry.home_quaternion)
    if forces is None:
        f = gsp.static_equilibrium_forces(gsp.plant.CreateDefaultContext())
        source = builder.AddSystem(ConstantVectorSource(f))
    else:
        source = builder.AddSystem(TrajectorySource(PiecewisePolynomial.ZeroOrderHold(
            loop.desired.time[:len(forces)], forces.T)))
        disturbance = builder.AddSystem(PlatformDisturbance(gsp, loop.scenario.disturbance,
                                                            loop.scenario.time_step))
        builder.Connect(disturbance.spatial_forces_output,
                        gsp.plant.get_applied_spatial_force_input_port())
    builder.Connect(source.get_output_port(), gsp.plant.get_actuation_input_port())
    return builder.Build()


# The Python callbacks of the loop's systems, by system (instrumented run only).
CALLBACKS = {
    "controller (LegController)": (_Base, ["_calc_forces"]),
    "FK estimator": (FkEstimator, ["_update", "_cold_start"]),
    "leg-space model": (LegSpaceDynamicsSystem, ["_calc"]),
    "loop-closure watchdog": (LoopClosureWatchdog, ["_calc_gaps"]),
    "disturbance": (PlatformDisturbance, ["_calc_forces", "_calc_vector", "_switch"]),
    "electric leg drives (compiled update)": (ElectricLegDrives, ["_step", "_start"]),
}


def instrumented(make_loop):
    """Builds a loop with each Python callback wrapped in a timer; returns (loop, timers)."""
    timers = {row: [0, 0.0] for row in CALLBACKS}
    nested = [0.0]  # time of callbacks run inside the current one (the model inside the
    originals = []  # controller's Eval): each row's time is its own, exclusive
    for row, (cls, names) in CALLBACKS.items():
        for name in names:
            original = getattr(cls, name)
            originals.append((cls, name, original))

            def timed(self, *args, _original=original, _row=row):
                outer, nested[0] = nested[0], 0.0
                start = time.perf_counter()
                try:
                    return _original(self, *args)
                finally:
                    spent = time.perf_counter() - start
                    timers[_row][0] += 1
                    timers[_row][1] += spent - nested[0]
                    nested[0] = outer + spent

            setattr(cls, name, functools.wraps(original)(timed))
    try:
        loop = make_loop()
    finally:
        for cls, name, original in originals:
            setattr(cls, name, original)
    return loop, timers


FIRST_SOLVE = """
import time
start = time.perf_counter()
from gsp_drake import ForwardKinematics, GspGeometry
imported = time.perf_counter()
geometry = GspGeometry.default()
fk = ForwardKinematics(geometry)
built = time.perf_counter()
fk.solve(geometry.home_leg_lengths + 0.01)
solved = time.perf_counter()
print(imported - start, built - imported, solved - built)
"""
NUMBA_FLOOR = """
import time
from numba import njit
@njit(cache=True)
def one(x):
    return x + 1.0
start = time.perf_counter()
one(1.0)
print(time.perf_counter() - start)
"""


def _fresh(code, runs=3):
    """Runs ``code`` as a file in fresh processes (after one run that fills numba's cache);
    returns the numbers each run printed."""
    with tempfile.TemporaryDirectory() as folder:
        script = f"{folder}/probe.py"
        with open(script, "w") as handle:
            handle.write(code)
        results = []
        for _ in range(runs + 1):
            done = subprocess.run([sys.executable, script], capture_output=True, text=True,
                                  cwd=folder, check=True)
            results.append([float(v) for v in done.stdout.split()])
    return results[1:]


def fk_figures(repeats):
    geometry = GspGeometry.default()
    fk = ForwardKinematics(geometry)
    position, quaternion = sample_poses(geometry, Workspace(), 2000, np.random.default_rng(1))
    r = inverse_kinematics(geometry, position, quaternion)
    fk.solve(r)
    single = []
    for row in r:
        start = time.perf_counter()
        fk.solve(row)
        single.append(time.perf_counter() - start)
    batch, guess = [], []
    for _ in range(max(repeats, 5)):
        start = time.perf_counter()
        fk.initializer.guess(r)
        guess.append(time.perf_counter() - start)
        start = time.perf_counter()
        fk.solve(r)
        batch.append(time.perf_counter() - start)
    first = _fresh(FIRST_SOLVE)
    floor = [f[0] for f in _fresh(NUMBA_FLOOR)]
    print("\nforward kinematics (medians)")
    print(f"  one solve, SVR guess + LM, Python call included: {np.median(single) * 1e6:.1f} µs")
    print(f"  batch of 2000: {np.median(batch) * 1e3:.2f} ms (the SVR guess alone "
          f"{np.median(guess) * 1e3:.2f} ms: 2000 x 993 kernel values; LM the rest)")
    print(f"  fresh process: import {np.median([f[0] for f in first]) * 1e3:.0f} ms, "
          f"ForwardKinematics() {np.median([f[1] for f in first]) * 1e3:.0f} ms, first solve "
          f"{np.median([f[2] for f in first]) * 1e3:.0f} ms; the first call of a trivial "
          f"cached numba kernel in a fresh process: {np.median(floor) * 1e3:.0f} ms")


def cueing_figures(scenario, repeats, manoeuvre="braking_stop"):
    """The cueing filter's cost per step, alone and in the loop (``manoeuvre``'s first
    ``scenario.duration`` s: the braking stop's onset is at 1 s)."""
    from pydrake.systems.primitives import LogVectorOutput

    from gsp_drake.cueing import report as cue_report
    from gsp_drake.cueing.motion_csv import VehicleMotion, load_manoeuvre
    from gsp_drake.cueing.washout import make_cueing_filter, simulate_cueing
    from gsp_drake.stack.desired_trajectory import DesiredSamples

    h, duration = scenario.time_step, scenario.duration
    steps = int(round(duration / h))
    motion = load_manoeuvre(manoeuvre)
    keep = motion.time <= duration + 1e-9
    motion = VehicleMotion(motion.time[keep], motion.specific_force[keep],
                           motion.angular_velocity[keep])
    plan = cue_report.plan_cue(motion, name=manoeuvre)  # what gsp-drake cue runs
    geometry = plan.loop.geometry
    grid = np.arange(steps + 3) * h
    samples = np.vstack([plan.motion.samples, plan.motion.samples[-1:],
                         plan.motion.samples[-1:]])

    def filter_alone():
        builder = DiagramBuilder()
        source = builder.AddSystem(TrajectorySource(PiecewisePolynomial.FirstOrderHold(
            grid, samples.T)))
        cueing = builder.AddSystem(make_cueing_filter(time_step=h,
                                                      home_position=geometry.home_position))
        builder.Connect(source.get_output_port(), cueing.GetInputPort("vehicle_motion"))
        LogVectorOutput(cueing.GetOutputPort("platform_pose"), builder, h)
        return builder.Build()

    filter_diagram = filter_alone()
    plain = build_closed_loop(scenario, "finite_time_smc")
    walls = {"filter": [], "simulate_cueing": [], "from_poses": [], "cue loop": [],
             "plain loop": []}
    for _ in range(repeats):  # interleaved
        walls["filter"].append(_advance(filter_diagram, grid[-1]))
        start = time.perf_counter()
        run = simulate_cueing(grid, samples, time_step=h, home_position=geometry.home_position)
        walls["simulate_cueing"].append(time.perf_counter() - start)
        start = time.perf_counter()
        DesiredSamples.from_poses(geometry, run.pose, h)
        walls["from_poses"].append(time.perf_counter() - start)
        walls["cue loop"].append(_advance(plan.loop.diagram, duration,
                                          plan.loop.default_context()))
        walls["plain loop"].append(_advance(plain.diagram, duration, plain.default_context()))
    median = {key: float(np.median(values)) for key, values in walls.items()}
    per_step = {key: value / len(grid) for key, value in median.items()
                if key in ("filter", "simulate_cueing", "from_poses")}
    per_step.update({key: median[key] / steps for key in ("cue loop", "plain loop")})
    print(f"\nmotion cueing: {manoeuvre}, first {duration:g} s at {h * 1e3:g} ms, medians of "
          f"{repeats} interleaved runs")
    print(f"{'part':<58}{'wall s':>8}{'µs/step':>9}")
    rows = (("cueing filter Diagram alone (source, filter, pose logger)", "filter"),
            ("simulate_cueing (build, run, both logs, checks)", "simulate_cueing"),
            ("DesiredSamples.from_poses (IK + central differences)", "from_poses"),
            ("cue closed loop (finite_time_smc on the filter's poses)", "cue loop"),
            (f"plain closed loop (finite_time_smc, {scenario.name})", "plain loop"))
    for label, key in rows:
        print(f"{label:<58}{median[key]:8.3f}{per_step[key] * 1e6:9.1f}")
    extra = per_step["simulate_cueing"] + per_step["from_poses"]
    print(f"a cue run's filter and desired samples per loop step: {extra * 1e6:.1f} µs, "
          f"{100 * extra / per_step['plain loop']:.1f} % of the plain loop's step; the cue "
          f"loop / plain loop: {median['cue loop'] / median['plain loop']:.3f}")


def reproduce_time():
    with tempfile.TemporaryDirectory() as folder:
        start = time.perf_counter()
        subprocess.run([sys.executable, "-m", "gsp_drake.cli", "reproduce", "--out", folder],
                       check=True, capture_output=True)
        return time.perf_counter() - start


def main():
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--scenario", default="complex_trajectory")
    parser.add_argument("--reproduce", action="store_true",
                        help="also time gsp-drake reproduce (about 15 s)")
    parser.add_argument("--cueing-only", action="store_true",
                        help="only the motion-cueing measurements")
    args = parser.parse_args()
    scenario = load_scenario(args.scenario)
    if args.cueing_only:
        cueing_figures(scenario, args.repeats)
        return
    steps = int(round(scenario.duration / scenario.time_step))
    loops = {"pd": lambda: build_closed_loop(scenario, "pd"),
             "finite_time_smc": lambda: build_closed_loop(scenario, "finite_time_smc"),
             "user computed-force": lambda: build_closed_loop(scenario, ComputedForce()),
             "finite_time_smc, electric drives": lambda: build_closed_loop(
                 load_scenario(args.scenario, overlay="{drives: {kind: electric}}"),
                 "finite_time_smc")}
    built = {name: make() for name, make in loops.items()}
    forces = {name: simulate(loop).signals["leg_forces"] for name, loop in built.items()}
    static = bare_plant(built["pd"])
    replays = {name: bare_plant(loop, forces[name]) for name, loop in built.items()}
    walls = {"static": [], **{f"replay {n}": [] for n in built}, **{n: [] for n in built}}
    for _ in range(args.repeats):  # interleaved, so that the machine's load hits all alike
        walls["static"].append(_advance(static, scenario.duration))
        for name, loop in built.items():
            walls[f"replay {name}"].append(_advance(replays[name], scenario.duration))
            walls[name].append(_advance(loop.diagram, scenario.duration,
                                        loop.default_context()))
    median = {key: float(np.median(values)) for key, values in walls.items()}
    floor = median["static"]
    print(f"{args.scenario}: {scenario.duration} s at {scenario.time_step * 1e3:g} ms, medians "
          f"of {args.repeats} interleaved runs (AdvanceTo, interruptible=False)")
    print(f"{'run':<36}{'wall s':>8}{'/ bare':>8}{'/ replay':>10}{'x real time':>13}")
    print(f"{'bare plant, static forces':<36}{floor:8.3f}{1.0:8.2f}{'':>10}"
          f"{scenario.duration / floor:13.2f}")
    for name in built:
        replay = median[f"replay {name}"]
        print(f"{'bare plant replaying ' + name:<36}{replay:8.3f}{replay / floor:8.2f}"
              f"{1.0:10.2f}{scenario.duration / replay:13.2f}")
        wall = median[name]
        print(f"{name + ' loop':<36}{wall:8.3f}{wall / floor:8.2f}{wall / replay:10.2f}"
              f"{scenario.duration / wall:13.2f}")
    for name, make in loops.items():
        loop, timers = instrumented(make)
        simulate(loop)  # warm-up
        for timer in timers.values():
            timer[0], timer[1] = 0, 0.0
        wall = simulate(loop).wall_time_s
        replay = median[f"replay {name}"]
        print(f"\nper-step cost, {name} loop ({wall / steps * 1e6:.0f} µs per step in this "
              "instrumented run)")
        print(f"{'system':<44}{'µs/step':>9}{'calls/step':>12}")
        print(f"{'plant, moving (its replay)':<44}{replay / steps * 1e6:9.1f}{1:12.2f}")
        python_total = 0.0
        for row, (calls, seconds) in timers.items():
            if calls:
                python_total += seconds
                print(f"{row:<44}{seconds / steps * 1e6:9.1f}{calls / steps:12.2f}")
        rest = wall - replay - python_total
        print(f"{'C++ systems, loggers, Drake dispatch (rest)':<44}{rest / steps * 1e6:9.1f}")
    fk_figures(args.repeats)
    cueing_figures(scenario, args.repeats)
    if args.reproduce:
        print(f"\ngsp-drake reproduce: {reproduce_time():.1f} s")


if __name__ == "__main__":
    main()
