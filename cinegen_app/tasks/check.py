"""The simulation stage: a planned task sampled at the command rate and every sample checked —
joint limits (position, velocity, acceleration), collisions (obstacles, self, grasped objects),
the singularity margin of the tool, a line move's deviation from its straight line.

    report = check_plan(plan)       # report.feasible, report.segments, report.problems

Collision distances come from the collision package (`CollisionModel.rows_at`, every checked
pair); singular values from `kinematics.analysis.task_state` (loops and locks included).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..collision.limit import collision_model
from ..kinematics.analysis import task_state
from ..model import Obstacle
from ..rotations import matrix_to_rpy
from .plan import Plan, Problem

__all__ = ["SegmentReport", "CheckReport", "check_plan", "SINGULAR_MARGIN", "LINE_TOLERANCE_M", "CHECK_RATE"]

#: smallest singular value of the tool's task (m or rad per rad | m) counted as singular
SINGULAR_MARGIN = 0.02
#: a line move's node farther than this from its straight line is a problem (m)
LINE_TOLERANCE_M = 0.001
#: samples per second of the check (the robot link's default command rate)
CHECK_RATE = 100.0
#: an object is grasped by the nodes closer than this to it when grasped (m): those pairs are contact
GRASP_CONTACT_M = 0.005


@dataclass
class SegmentReport:
    index: int
    waypoint: int
    name: str
    move: str
    duration: float  # s
    sigma_min: float = math.inf
    clearance: float = math.inf  # m, the closest checked pair (negative: penetrating)
    closest: str = ""
    limit_fraction: float = 0.0  # largest |q'|/vmax, |q''|/amax of the task joints
    line_error: float | None = None  # m, a line move's largest distance from its straight line
    problems: list[Problem] = field(default_factory=list)


@dataclass
class CheckReport:
    plan: Plan
    segments: list[SegmentReport]
    problems: list[Problem]
    cycle_time: float
    samples: int

    @property
    def feasible(self) -> bool:
        return not self.problems

    def problem_waypoints(self) -> set[int]:
        return {p.waypoint for p in self.problems}


def _rigid_group(kin, node: int) -> set[int]:
    """The node and its ancestors up to and including the first joint: what moves with the tool."""
    out = {node}
    robot = kin.robot
    n = node
    joints = set(kin.joints)
    while n != 0 and n not in joints:
        n = robot.node(n).pred
        out.add(n)
    return out


def _segment_of(traj, t: np.ndarray) -> np.ndarray:
    """Per time: the segment running (the later one where two overlap in a blend), -1 for none."""
    out = np.full(t.shape, -1, dtype=int)
    for i, seg in enumerate(traj.segments):
        out[(t >= seg.t0 - 1e-12) & (t <= seg.t1 + 1e-12)] = i
    return out


def _obstacle_at(ob: Obstacle, T: np.ndarray) -> Obstacle:
    return Obstacle(ob.id, ob.kind, ob.size, tuple(T[:3, 3]), tuple(matrix_to_rpy(T[:3, :3])))


def check_plan(plan: Plan, rate: float = CHECK_RATE, collisions: bool = True) -> CheckReport:
    robot, traj = plan.robot, plan.trajectory
    kin = robot.kin
    t = traj.times(rate)
    extra = sorted({ob.id: ob for name, ob in plan.objects.items()}.items())
    own = {ob.id for ob in robot.robot.obstacles}
    t = np.unique(np.concatenate([t, [s.t0 for s in traj.segments], [s.t1 for s in traj.segments],
                                  [e[0] for e in traj.events]]))
    t = t[(t >= 0) & (t <= traj.duration)]
    Q, QD, QDD = traj.sample(t)
    seg_idx = _segment_of(traj, t)
    lim = robot.limits
    cols = robot.cols
    reports = [SegmentReport(i, s.waypoint, s.name, s.move, s.law.duration) for i, s in enumerate(traj.segments)]
    problems = list(plan.problems)
    found: set[tuple] = set()

    def add(i: int, kind: str, detail: str) -> None:
        seg = traj.segments[i]
        key = (i, kind)
        if key in found:
            return
        found.add(key)
        p = Problem(seg.waypoint, seg.name if seg.waypoint >= 0 else "approach", kind, detail, i)
        reports[i].problems.append(p)
        problems.append(p)

    # joint limits: position, velocity, acceleration of the task joints
    vf = np.abs(QD[:, cols]) / lim.vmax
    af = np.abs(QDD[:, cols]) / lim.amax
    for i in range(len(reports)):
        m = seg_idx == i
        if not m.any():
            continue
        reports[i].limit_fraction = float(max(vf[m].max(), af[m].max()))
        if vf[m].max() > 1 + 1e-6:
            j = int(np.unravel_index(np.argmax(vf[m]), vf[m].shape)[1])
            add(i, "joint limit", f"{lim.names[j]} velocity at {100 * vf[m].max():.0f} % of its limit")
        if af[m].max() > 1 + 1e-6:
            j = int(np.unravel_index(np.argmax(af[m]), af[m].shape)[1])
            add(i, "joint limit", f"{lim.names[j]} acceleration at {100 * af[m].max():.0f} % of its limit")
        low = Q[m][:, cols] < lim.lower - 1e-9
        high = Q[m][:, cols] > lim.upper + 1e-9
        if low.any() or high.any():
            j = int(np.flatnonzero((low | high).any(axis=0))[0])
            add(i, "joint limit", f"{lim.names[j]} leaves its position limits")
    # singularity margin and line deviation
    ref: dict[tuple, int] = {}
    for k in range(t.size):
        i = seg_idx[k]
        if i < 0:
            continue
        seg = traj.segments[i]
        node = plan.tool_nodes[i]
        rows = 6
        wp = plan.task.waypoints[seg.waypoint] if seg.waypoint >= 0 else None
        if wp is not None and wp.pose is not None and wp.pose.rpy is None:
            rows = 3
        sv = task_state(kin, Q[k], node, rows).singular_values
        key = (node, rows)
        if key not in ref:
            top = float(sv[0]) if sv.size and sv[0] > 0 else 0.0
            ref[key] = max(1, int(np.sum(sv > max(1e-9, 1e-6 * top))))
        sigma = float(sv[:ref[key]].min()) if sv.size else math.inf
        reports[i].sigma_min = min(reports[i].sigma_min, sigma)
    for i, rep in enumerate(reports):
        if rep.sigma_min < SINGULAR_MARGIN:
            add(i, "singular", f"σ_min {rep.sigma_min:.4f} below the margin {SINGULAR_MARGIN}")
        seg = traj.segments[i]
        if seg.line is not None:
            node, a, b = seg.line
            inner = (t >= seg.t0) & (t <= seg.t1)
            for other in traj.segments:  # outside the blends' overlaps
                if other is not seg:
                    inner &= ~((t > other.t0) & (t < other.t1))
            if inner.any():
                P = np.array([robot.pose(q, node)[:3, 3] for q in Q[inner]])
                u = (b - a) / max(np.linalg.norm(b - a), 1e-12)
                d = P - a
                dev = np.linalg.norm(d - np.outer(d @ u, u), axis=1) if np.linalg.norm(b - a) > 1e-12 else np.linalg.norm(d, axis=1)
                rep.line_error = float(dev.max())
                if rep.line_error > LINE_TOLERANCE_M:
                    add(i, "line", f"the node leaves the straight line by {1000 * rep.line_error:.2f} mm")
    if collisions:
        _check_collisions(plan, t, Q, seg_idx, reports, add, own, [ob for _, ob in extra])
    return CheckReport(plan, reports, problems, traj.duration, int(t.size))


def _check_collisions(plan, t, Q, seg_idx, reports, add, own, obstacles) -> None:
    robot = plan.robot
    kin = robot.kin
    shapes_model = collision_model(robot.solver)
    if shapes_model.arrays.n_pairs == 0 and not obstacles:
        return
    names = {}
    for name, ob in plan.objects.items():  # the most readable name of each obstacle
        if ob.id in own:
            names.setdefault(ob.id, f"obstacle {ob.id}")
        elif not name.isdigit() and not name.startswith("obstacle ") and ob.id not in own:
            names[ob.id] = name
    task_obs = [ob for ob in obstacles if ob.id not in own]
    task_ids = {ob.id for ob in task_obs}
    tools = {g.object: _rigid_group(kin, g.node) for g in plan.grasps}
    any_tool = set().union(*tools.values()) if tools else _rigid_group(kin, robot.tool)
    o = robot.solver.options
    deepest: dict[int, tuple] = {}  # segment -> (deepest distance, what, node)
    for k in range(t.size):
        i = seg_idx[k]
        if i < 0:
            continue
        moved = []
        grasped = {}
        for ob in task_obs:
            name = names.get(ob.id, str(ob.id))
            T = plan.object_pose(name, float(t[k]), Q[k])
            moved.append(_obstacle_at(ob, T))
            for g in plan.grasps:
                if g.object == name and g.t0 <= t[k] <= g.t1:
                    grasped[ob.id] = g
        shapes_model.set_obstacles(moved)
        R = shapes_model.rows_at(np.ascontiguousarray(Q[k]), o.collision_influence_m, o.collision_margin_m,
                                 o.collision_xi_m, math.inf)
        a = R.arrays
        if a.n_pairs == 0:
            continue
        dist = np.array(R.dist[:a.n_pairs], dtype=float)
        for p in range(a.n_pairs):
            na = int(a.pnode[p, 0])
            if a.ptype[p] == 1:
                oid = int(a.obstacle_ids[int(a.pb[p])])
                # the gripper touches what it picks: task objects never collide with the tool's link
                if oid in task_ids and na in any_tool:
                    dist[p] = math.inf
                if oid in grasped and na in _rigid_group(kin, grasped[oid].node):
                    dist[p] = math.inf
        p = int(np.argmin(dist))
        d = float(dist[p])
        if not math.isfinite(d):
            continue
        na, nb = int(a.pnode[p, 0]), int(a.pnode[p, 1])
        if a.ptype[p] == 1:
            what = names.get(int(a.obstacle_ids[int(a.pb[p])]), f"obstacle {int(a.obstacle_ids[int(a.pb[p])])}")
            label = f"node {na} and {what}"
        else:
            what = f"node {nb}"
            label = f"nodes {na} and {nb}"
        if d < reports[i].clearance:
            reports[i].clearance, reports[i].closest = d, label
            if d < 0.0:
                deepest[i] = (d, what, na)
    shapes_model.set_obstacles([])
    for i, (d, what, na) in sorted(deepest.items()):
        add(i, "collision", f"collision with {what} (node {na}, {1000 * -d:.1f} mm deep)")
