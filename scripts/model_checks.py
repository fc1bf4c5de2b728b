"""Prints the model figures quoted in the README: assembly gap, degrees of freedom, leg
lengths against IK, the loop-closure gap through a driven 2 s motion, and the drift under the
static-equilibrium forces.

    python scripts/model_checks.py

The functions are also what tests/test_model.py asserts on.
"""

import dataclasses

import numpy as np
from pydrake.systems.analysis import Simulator

from gsp_drake.geometry import GspGeometry
from gsp_drake.kinematics import Workspace, inverse_kinematics, rpy_quaternion, sample_poses
from gsp_drake.model import make_plant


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


def main():
    geometry = GspGeometry.default()
    builder, gsp = make_plant(geometry)
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    pc = gsp.plant.GetMyMutableContextFromRoot(context)
    p, q = sample_poses(geometry, Workspace(), 500, np.random.default_rng(0))
    gaps, leg_errors, dofs = [], [], set()
    for k in range(len(p)):
        gsp.assemble(pc, p[k], q[k])
        gaps.append(gsp.loop_closure_gaps(pc).max())
        # Leg lengths measured between the joint centres the bodies carry, not from q.
        on_legs, _ = gsp.ball_points(pc)
        p_WA = np.array([gsp.plant.EvalBodyPoseInWorld(pc, b).translation() for b in gsp.lower])
        measured = np.linalg.norm(on_legs - p_WA, axis=1)
        leg_errors.append(np.abs(measured - inverse_kinematics(geometry, p[k], q[k])).max())
        if k % 50 == 0:
            dofs.add(int(gsp.plant.num_velocities()
                         - np.linalg.matrix_rank(gsp.constraint_jacobian(pc))))
    print(f"assembly over {len(p)} workspace poses: max loop gap {max(gaps):.2e} m, "
          f"max |r_plant - r_IK| {max(leg_errors):.2e} m, closed-chain DOF {sorted(dofs)}")
    motion = simulate_driven_motion(diagram, gsp, duration=2.0)
    print(f"driven 2 s motion (peak {motion.max_displacement_m * 100:.1f} cm): max loop gap "
          f"{motion.max_loop_gap_m:.2e} m")
    drift, gap = equilibrium_drift(diagram, gsp, p[0], q[0], duration=1.0)
    print(f"static-equilibrium forces held 1 s: drift {drift:.2e} m, max loop gap {gap:.2e} m")


if __name__ == "__main__":
    main()
