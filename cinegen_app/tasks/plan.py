"""A task on a robot: waypoints resolved to joint values (IK for poses, IK along line moves),
segments time-parameterised within the joint limits x speed, blends, grasp / release / wait events.

`plan_task` never raises for a waypoint the robot cannot reach: it records a `Problem` naming the
waypoint and goes on from the last reachable configuration, so `task check` names every problem.
A task the file format or the robot cannot describe (unknown joint, node, object) is a TaskError.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from ..kinematics.analysis import task_state
from ..model import Obstacle
from .format import Task, TaskError
from .profile import LinePath, Segment, SplinePath, Trajectory, law_for
from .robot import TaskRobot, pose_matrix

__all__ = ["Problem", "Plan", "Grasp", "plan_task", "LINE_STEP_M", "LINE_STEP_RAD", "APPROACH_SPEED"]

#: spacing of the IK nodes along a line move (m, rad of the slerp)
LINE_STEP_M = 0.002
LINE_STEP_RAD = math.radians(1.0)
#: a line move whose IK nodes jump by more than this (rad or m per node) needs a reconfiguration
LINE_JUMP = 0.2
#: a line whose IK stops where the tool's smallest singular value is below this went through a singularity
SINGULAR_NEAR = 0.02
#: the move from where the robot is to the first waypoint runs at this fraction of the task speed
APPROACH_SPEED = 0.5


@dataclass
class Problem:
    """What makes a task infeasible: at waypoint `waypoint` (index, -1 for the task), `kind`
    (unreachable, joint limit, collision, singular, line, velocity, acceleration), and the detail."""

    waypoint: int
    name: str
    kind: str
    detail: str
    segment: int = -1  # the segment it was found on (-1: at the waypoint itself)

    def __str__(self) -> str:
        where = f"waypoint {self.waypoint + 1} {self.name!r}" if self.waypoint >= 0 else "task"
        return f"{where}: {self.kind}: {self.detail}"


@dataclass
class Grasp:
    """An object attached to the tool from t0 to t1 (inf: to the end); offset = tool_T_object."""

    object: str
    obstacle: int
    node: int
    t0: float
    t1: float
    offset: np.ndarray
    release_pose: np.ndarray | None = None  # where it was put down (base frame), None while held


@dataclass
class Plan:
    task: Task
    robot: TaskRobot
    trajectory: Trajectory
    waypoint_q: list  # full q per waypoint (None for an unreachable one; an action's is the one before)
    problems: list[Problem]
    objects: dict  # task object name -> Obstacle (SI); also the robot's obstacles by "obstacle N"
    grasps: list[Grasp]
    warnings: list[str] = field(default_factory=list)
    tool_nodes: list = field(default_factory=list)  # per segment: the node its tool path is drawn for

    @property
    def feasible(self) -> bool:
        return not self.problems

    def object_pose(self, name: str, t: float, q) -> np.ndarray:
        """4x4 pose of an object at time t with the robot at q (moving with the tool while grasped)."""
        ob = self.objects[name]
        for g in self.grasps:
            if g.object == name and g.t0 <= t <= g.t1:
                return self.robot.pose(q, g.node) @ g.offset
        for g in reversed(self.grasps):  # released: where it was put down
            if g.object == name and g.t1 < t and g.release_pose is not None:
                return g.release_pose
        return obstacle_matrix(ob)


def obstacle_matrix(ob: Obstacle) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = ob.xyz
    T[:3, :3] = Rotation.from_euler("xyz", ob.rpy).as_matrix()
    return T


def _objects(task: Task, robot: TaskRobot, extra_obstacles) -> dict:
    out: dict[str, Obstacle] = {}
    obstacles = robot.obstacles() + list(extra_obstacles)
    for ob in obstacles:
        out[f"obstacle {ob.id}"] = ob
        out[str(ob.id)] = ob
        out[f"{ob.kind}{ob.id}"] = ob
    next_id = max([ob.id for ob in obstacles], default=0) + 1
    for k, (name, spec) in enumerate(task.objects.items()):
        out[name] = Obstacle(next_id + k, spec["kind"], tuple(spec["size"]), tuple(spec["xyz"]), tuple(spec["rpy"]))
    return out


def _line_nodes(Ta: np.ndarray, Tb: np.ndarray) -> int:
    dist = float(np.linalg.norm(Tb[:3, 3] - Ta[:3, 3]))
    ang = float(np.linalg.norm(Rotation.from_matrix(Ta[:3, :3].T @ Tb[:3, :3]).as_rotvec()))
    return max(2, int(math.ceil(max(dist / LINE_STEP_M, ang / LINE_STEP_RAD))) + 1)


def _solve_line(robot: TaskRobot, q0, node: int, Ta, Tb, orient: bool):
    """IK nodes along the straight line Ta -> Tb (orientation slerped): (s, Q, failed_at) where
    failed_at is the fraction of the line where the IK first failed (None if every node converged)."""
    n = _line_nodes(Ta, Tb)
    s = np.linspace(0.0, 1.0, n)
    slerp = Slerp([0.0, 1.0], Rotation.from_matrix(np.stack([Ta[:3, :3], Tb[:3, :3]])))
    Rs = slerp(s).as_matrix()
    Q = [np.asarray(q0, dtype=float)]
    q = Q[0]
    for k in range(1, n):
        T = np.eye(4)
        T[:3, :3] = Rs[k]
        T[:3, 3] = Ta[:3, 3] + s[k] * (Tb[:3, 3] - Ta[:3, 3])
        res = robot.solve_pose(q, node, T, orient)
        jump = float(np.max(np.abs(res.q - q))) if res.converged else 0.0
        if not res.converged or jump > LINE_JUMP:
            return s[:k], np.asarray(Q), float(s[k])
        q = res.q
        Q.append(q)
    return s, np.asarray(Q), None


def plan_task(task: Task, robot: TaskRobot, q_current=None, extra_obstacles=()) -> Plan:
    """Resolve and time-parameterise `task` on `robot` starting from q_current (default: home)."""
    q_prev = robot.home() if q_current is None else np.asarray(q_current, dtype=float).copy()
    q_start = q_prev.copy()
    problems: list[Problem] = []
    warnings: list[str] = []
    objects = _objects(task, robot, extra_obstacles)
    tool = robot.tool
    wq: list = []
    moves: list[tuple] = []  # (waypoint index, move, path, line info, tool node)
    for k, wp in enumerate(task.waypoints):
        where = task.where(k)
        if wp.is_action:
            if wp.object is not None and wp.object not in objects:
                names = sorted(n for n in objects if not n.isdigit())
                raise TaskError(f"{where}: object {wp.object!r} is neither a task object nor an obstacle "
                                f"of robot {robot.name!r} ({', '.join(names) or 'none'})")
            wq.append(q_prev.copy())
            moves.append((k, "action", None, None, tool))
            continue
        move = "joint" if k == 0 else wp.move
        line = None
        if wp.pose is not None:
            node = robot.node(wp.pose.link, where)
            tool = node
            T = pose_matrix(wp.pose.xyz, wp.pose.rpy)
            orient = wp.pose.rpy is not None
        else:
            q_goal = q_prev.copy()
            for jn, v in wp.joints.items():
                c = robot.joint_column(jn, where)
                q_goal[c] = robot.from_file(c, v)
            bad = [(jn, c) for jn, c in robot.by_name.items() if not robot.lo[c] - 1e-9 <= q_goal[c] <= robot.hi[c] + 1e-9]
            if bad:
                jn, c = bad[0]
                u = "°" if robot.revolute[c] else " mm"
                problems.append(Problem(k, wp.name, "joint limit",
                                        f"{jn} = {robot.to_file(c, q_goal[c]):.4g}{u} beyond "
                                        f"[{robot.to_file(c, robot.lo[c]):.4g}, {robot.to_file(c, robot.hi[c]):.4g}]{u}"))
                wq.append(None)
                continue
            if robot.loops:
                res = robot.close_loops(q_goal)
                if not res.converged:
                    problems.append(Problem(k, wp.name, "unreachable", "the loops do not close at these joints"))
                    wq.append(None)
                    continue
                q_goal = res.q
            node, orient = tool, True
            T = robot.pose(q_goal, node)
        if move == "line":
            Ta = robot.pose(q_prev, node)
            s, Q, failed = _solve_line(robot, q_prev, node, Ta, T, orient)
            if failed is not None:
                sv = task_state(robot.kin, Q[-1], node, 6 if orient else 3).singular_values
                if sv.size and sv[-1] < SINGULAR_NEAR:
                    problems.append(Problem(k, wp.name, "singular", f"line through a singularity at "
                                            f"{100 * failed:.0f} % (σ_min {sv[-1]:.4f})"))
                else:
                    problems.append(Problem(k, wp.name, "line", f"line leaves the workspace at {100 * failed:.0f} %"))
                wq.append(None)
                continue
            if wp.pose is None and np.max(np.abs(Q[-1] - q_goal)) > 1e-4:
                warnings.append(f"{where}: the line ends in another configuration than the waypoint's joints")
            path = SplinePath(s, Q)
            line = (node, Ta[:3, 3].copy(), T[:3, 3].copy())
            q_goal = Q[-1].copy()
        else:
            if wp.pose is not None:
                res = robot.solve_pose(q_prev, node, T, orient, restarts=8)
                if not res.converged:
                    problems.append(Problem(k, wp.name, "unreachable",
                                            f"node {node} cannot reach the pose (IK {res.status}, "
                                            f"{1000 * res.target_error_m:.1f} mm away)"))
                    wq.append(None)
                    continue
                q_goal = res.q
            if robot.loops:
                path = _loop_joint_path(robot, q_prev, q_goal)
                if path is None:
                    problems.append(Problem(k, wp.name, "unreachable", "the loops do not close on the way"))
                    wq.append(None)
                    continue
            else:
                path = LinePath(q_prev, q_goal)
        wq.append(q_goal.copy())
        moves.append((k, move, path, line, node))
        q_prev = q_goal
    traj, tool_nodes = _timing(task, robot, q_start, moves, warnings)
    grasps = _grasps(task, robot, traj, objects, wq)
    return Plan(task, robot, traj, wq, problems, objects, grasps, warnings, tool_nodes)


def _loop_joint_path(robot: TaskRobot, qa, qb):
    """A closed-loop robot's joint move: the actuated joints interpolated, the loops closed at each node."""
    n = max(2, int(math.ceil(np.max(np.abs(qb - qa)[robot.cols]) / math.radians(2.0))) + 1)
    s = np.linspace(0.0, 1.0, n)
    Q = [qa]
    for k in range(1, n - 1):
        q = Q[-1].copy()
        q[robot.cols] = qa[robot.cols] + s[k] * (qb - qa)[robot.cols]
        res = robot.close_loops(q)
        if not res.converged:
            return None
        Q.append(res.q)
    Q.append(qb)
    return SplinePath(s, np.asarray(Q))


def _blend_time(robot: TaskRobot, a: Segment, b: Segment, blend_m: float) -> float:
    """Ramp time shared by the end of a and the start of b: at least both natural ramps, long
    enough for the tool to start rounding the corner `blend_m` before the waypoint."""
    t_nat = max(a.law.t2, b.law.t1)
    la = _tool_length(robot, a)
    lb = _tool_length(robot, b)
    want = []
    if la > 0:
        want.append(2.0 * min(blend_m / la, 0.5) / a.law.v)
    if lb > 0:
        want.append(2.0 * min(blend_m / lb, 0.5) / b.law.v)
    return max(t_nat, min(want) if want else t_nat)


def _tool_length(robot: TaskRobot, seg: Segment) -> float:
    s = np.linspace(0.0, 1.0, 21)
    Q = seg.path(s)
    P = np.array([robot.pose(q)[:3, 3] for q in Q])
    return float(np.sum(np.linalg.norm(np.diff(P, axis=0), axis=1)))


def _timing(task: Task, robot: TaskRobot, q_start, moves, warnings):
    """Segments on one time axis: each move's time law (blends share a ramp), actions as events."""
    lim = robot.limits
    vmax = np.full(robot.kin.n, np.inf)
    amax = np.full(robot.kin.n, np.inf)
    vmax[robot.cols], amax[robot.cols] = lim.vmax, lim.amax
    if robot.loops:  # passive joints: bounded through the actuated ones only
        passive = np.setdiff1d(np.arange(robot.kin.n), robot.cols)
        vmax[passive], amax[passive] = np.inf, np.inf
    wps = task.waypoints
    # blended waypoint k: a move followed directly by a move
    blended = set()
    for i, (k, move, *_rest) in enumerate(moves):
        if move == "action" or not wps[k].blend:
            continue
        nxt = moves[i + 1] if i + 1 < len(moves) else None
        if nxt is None or nxt[1] == "action":
            warnings.append(f"{task.where(k)}: blend ignored (the robot stops here: "
                            f"{'last waypoint' if nxt is None else 'an action follows'})")
            continue
        blended.add(i)
    segs: list[Segment] = []
    tool_nodes = []
    events = []
    seg_of_move = {}
    for i, (k, move, path, line, node) in enumerate(moves):
        if move == "action":
            continue
        wp = wps[k]
        sp = wp.speed if wp.speed is not None else task.speed
        if not segs:  # the first move starts from wherever the robot is: slowly
            sp *= APPROACH_SPEED
        law = law_for(path, vmax, amax, sp, (i - 1) in blended, i in blended)
        segs.append(Segment(k, wp.name, move, path, law, blended=i in blended, speed=sp, line=line))
        tool_nodes.append(node)
        seg_of_move[i] = len(segs) - 1
    # blends: the two ramps over one time (re-planned with the forced ramp)
    for i in sorted(blended):
        a, b = segs[seg_of_move[i]], segs[seg_of_move[i + 1]]
        tb = _blend_time(robot, a, b, wps[moves[i][0]].blend / 1000.0)
        a.law = law_for(a.path, vmax, amax, a.speed, True, True, t1_min=a.law.t1, t2_min=tb)
        b.law = law_for(b.path, vmax, amax, b.speed, True, True, t1_min=tb, t2_min=b.law.t2)
        tb = min(a.law.t2, b.law.t1)
        a.law.t2 = b.law.t1 = max(a.law.t2, b.law.t1)
        for s in (a, b):  # keep s = 1 at the end with the common ramp
            s.law.v = min(s.law.v, 2.0 / (s.law.t1 + s.law.t2))
            s.law.tc = max(0.0, 1.0 / s.law.v - 0.5 * (s.law.t1 + s.law.t2))
    # the time axis
    t = 0.0
    si = 0
    overlap = 0.0
    for i, (k, move, *_rest) in enumerate(moves):
        if move == "action":
            wp = wps[k]
            events.append((t, k, wp.action))
            if wp.action == "wait":
                t += wp.s
            continue
        seg = segs[si]
        seg.t0 = t - overlap
        t = seg.t1
        overlap = seg.law.t2 if i in blended else 0.0
        si += 1
    return Trajectory(q_start, segs, events, t), tool_nodes


def _grasps(task: Task, robot: TaskRobot, traj: Trajectory, objects: dict, wq) -> list[Grasp]:
    out: list[Grasp] = []
    held: dict[str, Grasp] = {}
    for t, k, action in traj.events:
        wp = task.waypoints[k]
        if action == "grasp":
            name = wp.object
            if name in held:
                raise TaskError(f"{task.where(k)}: object {name!r} is already grasped")
            q = wq[k]
            node = _tool_before(task, robot, k)
            T_obj = _current_pose(out, name, objects, robot)
            g = Grasp(name, objects[name].id, node, t, math.inf, np.linalg.inv(robot.pose(q, node)) @ T_obj)
            held[name] = g
            out.append(g)
        elif action == "release":
            names = [wp.object] if wp.object is not None else list(held)
            for name in names:
                g = held.pop(name, None)
                if g is None:
                    raise TaskError(f"{task.where(k)}: object {name!r} is not grasped")
                g.t1 = t
                g.release_pose = robot.pose(wq[k], g.node) @ g.offset
    return out


def _current_pose(grasps, name, objects, robot) -> np.ndarray:
    for g in reversed(grasps):
        if g.object == name and g.release_pose is not None:
            return g.release_pose
    return obstacle_matrix(objects[name])


def _tool_before(task: Task, robot: TaskRobot, k: int) -> int:
    for wp in reversed(task.waypoints[:k]):
        if wp.pose is not None:
            return robot.node(wp.pose.link, "")
    return robot.tool
