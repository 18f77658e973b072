"""Load a robot, compute its forward kinematics, solve inverse kinematics, check the answer.

The core API without a server or a browser: `load_robot` reads robots/panda.raff (the 7-dof
Franka Panda), `Kinematics` gives the pose of every node for a joint vector, `Solver.solve`
finds joints that put the hand's TCP (node 9) at a target pose, and the forward kinematics of
those joints checks the result. Values are SI inside (rad, m); printed in degrees and mm.

Run from the repository root:

    .venv/bin/python examples/01_load_and_solve.py
"""

from __future__ import annotations

import numpy as np

from cinegen_app import Kinematics, Solver, load_robot
from cinegen_app.rotations import matrix_to_rotvec, matrix_to_rpy

HAND = 9  # the Franka Hand TCP frame (robots/panda.raff: "Node ids: ... hand TCP frame 9")


def fmt(values, digits: int = 3) -> str:
    return "[" + ", ".join(f"{v:.{digits}f}" for v in values) + "]"


def describe(T: np.ndarray) -> str:
    return f"xyz {fmt(T[:3, 3] * 1000.0)} mm, rpy {fmt(np.degrees(matrix_to_rpy(T[:3, :3])))} deg"


def main() -> None:
    document = load_robot("robots/panda.raff")
    robot = document.robots["panda"]
    kin = Kinematics(robot)
    print(f"robot {robot.name}: {kin.n} joints {kin.joint_names}, nodes {kin.nodes}")

    # Forward kinematics: a joint vector (rad) -> {node id: 4x4 pose in the base frame, m}.
    home = kin.home()  # the file's theta values: the Panda's "ready" pose
    q_goal = home + np.radians([20.0, 15.0, -10.0, 25.0, 5.0, -20.0, 30.0])
    target = kin.forward(q_goal)[HAND]
    print(f"goal joints (deg): {fmt(np.degrees(q_goal), 6)}")
    print(f"FK: hand at {describe(target)}")

    # Inverse kinematics: a full-pose target on the hand, solved from home. The Panda is
    # redundant (7 joints, 6 dof), so the joints found need not be q_goal; the pose must be.
    solver = Solver(kin)
    result = solver.solve(home, targets={HAND: target})
    print(f"IK from home: {result.status} in {result.iterations} iterations, "
          f"manipulability {result.manipulability:.4f}")
    print(f"solved joints (deg): {fmt(np.degrees(result.q), 6)}")

    # Check by forward kinematics of the solved joints.
    reached = kin.forward(result.q)[HAND]
    pos_err_mm = np.linalg.norm(reached[:3, 3] - target[:3, 3]) * 1000.0
    rot_err_deg = np.degrees(np.linalg.norm(matrix_to_rotvec(target[:3, :3].T @ reached[:3, :3])))
    print(f"FK of the solution: hand at {describe(reached)}")
    print(f"check: position error {pos_err_mm:.2e} mm, rotation error {rot_err_deg:.2e} deg")
    if not result.converged:
        raise SystemExit(f"IK did not converge: {result.status}")


if __name__ == "__main__":
    main()
