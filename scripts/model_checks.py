"""Prints the model figures quoted in the README: assembly gap, degrees of freedom, leg
lengths against IK, the loop-closure gap through a driven 2 s motion, and the drift under the
static-equilibrium forces.

    python scripts/model_checks.py
"""

import numpy as np

from gsp_drake.geometry import GspGeometry
from gsp_drake.kinematics import inverse_kinematics
from gsp_drake.model import make_plant
from gsp_drake.model_checks import equilibrium_drift, simulate_driven_motion
from gsp_drake.workspace import Workspace, sample_poses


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
