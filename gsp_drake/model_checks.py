"""Checks that the Drake model is the paper's mechanism, shared by the tests and by
scripts/model_checks.py (which prints the figures)."""

import dataclasses

import numpy as np
from pydrake.systems.analysis import Simulator

from gsp_drake.kinematics import inverse_kinematics
from gsp_drake.workspace import rpy_quaternion


@dataclasses.dataclass
class DrivenMotion:
    max_loop_gap_m: float
    max_displacement_m: float
    final_leg_error_m: float


def simulate_driven_motion(diagram, gsp, duration=2.0, frequency_hz=0.8):
    """Drives the platform through a smooth motion of a few cm and degrees (peak 6 cm) with
    leg forces = static-equilibrium forces + leg-space PD (the open-loop platform is unstable),
    and records the largest loop-closure gap."""
    geometry = gsp.geometry
    context = diagram.CreateDefaultContext()
    pc = gsp.plant.GetMyMutableContextFromRoot(context)
    gsp.assemble(pc, geometry.home_position, geometry.home_quaternion)
    f0 = gsp.static_equilibrium_forces(pc)
    w = 2 * np.pi * frequency_hz

    def desired(t):
        s = 1 - np.cos(w * t)
        p = geometry.home_position + s * np.array([0.03, -0.02, 0.02])
        return inverse_kinematics(geometry, p, rpy_quaternion(0.05 * s, -0.03 * s, 0.04 * s))

    simulator = Simulator(diagram, context)
    simulator.Initialize()
    port = gsp.plant.get_actuation_input_port()
    worst, moved = 0.0, 0.0
    steps = int(round(duration / gsp.plant.time_step()))
    for k in range(1, steps + 1):
        t = k * gsp.plant.time_step()
        r_dot_g = (desired(t + 1e-5) - desired(t - 1e-5)) / 2e-5
        port.FixValue(pc, f0 + 2000 * (desired(t) - gsp.leg_lengths(pc))
                      + 60 * (r_dot_g - gsp.leg_velocities(pc)))
        simulator.AdvanceTo(t)
        worst = max(worst, gsp.loop_closure_gaps(pc).max())
        moved = max(moved, np.linalg.norm(gsp.platform_pose(pc)[0] - geometry.home_position))
    return DrivenMotion(max_loop_gap_m=float(worst), max_displacement_m=float(moved),
                        final_leg_error_m=float(np.abs(desired(duration)
                                                       - gsp.leg_lengths(pc)).max()))


def equilibrium_drift(diagram, gsp, position, quaternion, duration=1.0, scale=1.0):
    """Holds ``scale`` x the static-equilibrium forces of the pose for ``duration`` s; returns
    the platform's displacement (m) and the largest loop-closure gap (m)."""
    context = diagram.CreateDefaultContext()
    pc = gsp.plant.GetMyMutableContextFromRoot(context)
    gsp.assemble(pc, position, quaternion)
    gsp.plant.get_actuation_input_port().FixValue(pc, scale *
                                                  gsp.static_equilibrium_forces(pc))
    simulator = Simulator(diagram, context)
    simulator.Initialize()
    worst = 0.0
    for t in np.arange(0.01, duration + 1e-9, 0.01):
        simulator.AdvanceTo(t)
        worst = max(worst, gsp.loop_closure_gaps(pc).max())
    p, _ = gsp.platform_pose(pc)
    return float(np.linalg.norm(p - position)), float(worst)
