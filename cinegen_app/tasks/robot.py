"""A robot as tasks see it: kinematics, joint names and limits, the tool node, IK, file units."""

from __future__ import annotations

import math

import numpy as np

from ..collision.limit import solver_for
from ..kinematics import Kinematics, Solver, Target
from ..model import Obstacle
from ..robot.limits import JointLimits, joint_limits
from ..rotations import rpy_to_matrix
from .format import Task, TaskError

__all__ = ["TaskRobot", "pose_matrix"]

#: IK tolerances of waypoints and line nodes (m, rad)
IK_TOL_M = 1e-6
IK_TOL_RAD = 1e-6


def pose_matrix(xyz_mm, rpy_deg=None) -> np.ndarray:
    """4x4 (m) from file units: xyz in mm, rpy in degrees (fixed x-y-z, as RAFF obstacles)."""
    T = np.eye(4)
    T[:3, 3] = np.asarray(xyz_mm, dtype=float) / 1000.0
    if rpy_deg is not None:
        T[:3, :3] = rpy_to_matrix(np.radians(np.asarray(rpy_deg, dtype=float)))
    return T


class TaskRobot:
    """One robot of a document, with what planning and checking a task need.

    joints: the joints a task names (every joint of a serial or tree robot; the actuated ones of
    a closed-loop robot); `limits` are theirs (the robot link's limits). q is always the full
    joint vector of `kin` (SI)."""

    def __init__(self, robot, kin: Kinematics | None = None, solver: Solver | None = None):
        self.robot = robot
        self.name = robot.name
        self.kin = kin if kin is not None else Kinematics(robot)
        kin = self.kin
        self.solver = solver if solver is not None else solver_for(kin)
        self.loops = bool(kin.loops)
        ids = list(kin.actuated) if (self.loops and kin.actuated) else list(kin.joints)
        self.limits: JointLimits = joint_limits(robot, kin, ids if self.loops and kin.actuated else None)
        self.joint_ids = ids
        self.cols = np.array([kin.joint_index[j] for j in ids], dtype=int)
        self.by_name = {robot.links[j].joint_name: c for j, c in zip(ids, self.cols)}
        self.all_names = {robot.links[j].joint_name: kin.joint_index[j] for j in kin.joints}
        self.revolute = np.asarray(kin.revolute, dtype=bool)
        self.lo = np.asarray(kin.limits, dtype=float).reshape(-1, 2)[:, 0]
        self.hi = np.asarray(kin.limits, dtype=float).reshape(-1, 2)[:, 1]
        self.tool = self._default_tool()

    # -------------------------------------------------------------- names and units
    def _default_tool(self) -> int:
        for c in getattr(self.robot, "sensor_constraints", []) or []:
            return int(c.node)
        return int(list(self.kin.nodes)[-1])

    def node(self, link: str, where: str) -> int:
        """The node id of `link` (an id or a name); TaskError naming `where` otherwise."""
        s = str(link).strip()
        if s.lstrip("-").isdigit() and int(s) in self.kin.index:
            return int(s)
        try:
            return int(self.kin.node_id(s))
        except KeyError:
            ids = ", ".join(str(n) for n in self.kin.nodes)
            raise TaskError(f"{where}: pose.link: robot {self.name!r} has no node {s!r} (ids: {ids})") from None

    def joint_column(self, name: str, where: str) -> int:
        if name in self.by_name:
            return int(self.by_name[name])
        if name in self.all_names and self.loops:
            raise TaskError(f"{where}: joints.{name}: a passive joint of the closed loops (give the actuated "
                            f"ones: {', '.join(self.by_name)})")
        raise TaskError(f"{where}: joints.{name}: robot {self.name!r} has no joint {name!r} "
                        f"(joints: {', '.join(self.by_name)})")

    def from_file(self, col: int, value: float) -> float:
        return math.radians(value) if self.revolute[col] else value / 1000.0

    def to_file(self, col: int, value: float) -> float:
        return math.degrees(value) if self.revolute[col] else value * 1000.0

    def joints_file(self, q) -> dict[str, float]:
        """The task joints of q in file units (deg / mm), by name."""
        return {n: round(self.to_file(int(c), float(q[c])), 6) for n, c in self.by_name.items()}

    # -------------------------------------------------------------- kinematics
    def pose(self, q, node: int | None = None) -> np.ndarray:
        return np.asarray(self.kin.forward(q)[self.tool if node is None else node], dtype=float)

    def home(self) -> np.ndarray:
        return np.asarray(self.kin.home(), dtype=float)

    def solve_pose(self, q0, node: int, T: np.ndarray, orient: bool, restarts: int = 0):
        """IK from q0 to the node pose T (position only unless orient); the SolveResult."""
        target = Target(T, 3, 3) if orient else Target(T[:3, 3].copy(), 3, 0)
        return self.solver.solve(np.asarray(q0, dtype=float), {node: target}, tolerance_m=IK_TOL_M,
                                 tolerance_rad=IK_TOL_RAD, restarts=restarts, seed=0, avoid=False)

    def close_loops(self, q):
        """q with the actuated joints held and the loops closed (a SolveResult), for closed-loop robots."""
        locked = {j: float(q[self.kin.joint_index[j]]) for j in self.joint_ids}
        return self.solver.solve(np.asarray(q, dtype=float), None, locked, avoid=False)

    def obstacles(self) -> list[Obstacle]:
        return list(self.robot.obstacles)


def load_task_robot(robot_path: str, task: Task, xacro_args=None):
    """(TaskRobot, document obstacles) of the task's robot in `robot_path` (its only or first one
    when the task names none)."""
    from ..loading import load_robot

    doc = load_robot(robot_path, xacro_args)
    if not doc.robots:
        raise TaskError(f"{robot_path}: no robot")
    name = task.robot if task.robot in doc.robots else next(iter(doc.robots))
    if task.robot is not None and task.robot not in doc.robots and len(doc.robots) > 1:
        raise TaskError(f"{task.source}: robot {task.robot!r} is not in {robot_path} ({', '.join(doc.robots)})")
    return TaskRobot(doc.robots[name]), list(doc.obstacles)
