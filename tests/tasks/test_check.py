"""The simulation check against independent truths: forward kinematics of the sampled
trajectory (the line), finite differences (the limits), the obstacle's geometry (collisions),
a closed-form wrist singularity (Puma 560 at q5 = 0)."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest

from task_helpers import FIVE, robot, task

from cinegen_app.tasks import TaskError
from cinegen_app.tasks.check import check_plan
from cinegen_app.tasks.plan import plan_task
from cinegen_app.tasks.robot import pose_matrix


@pytest.fixture(scope="module")
def panda():
    return robot("panda-table")


@pytest.fixture(scope="module")
def five(panda):
    plan = plan_task(task(), panda)
    return plan, check_plan(plan)


def test_the_five_waypoint_task_is_feasible(five):
    plan, report = five
    assert report.feasible, report.problems
    assert [s.name for s in report.segments] == ["start", "above", "down", "away"]
    assert report.cycle_time == pytest.approx(plan.trajectory.duration)
    assert all(0 < s.limit_fraction <= 1 for s in report.segments[1:])
    assert 0 < report.segments[2].clearance < 0.2  # above the table, near it


def test_limits_hold_by_finite_differences(five, panda):
    plan, _ = five
    dt = 1e-3
    t = np.arange(0, plan.trajectory.duration, dt)
    q = plan.trajectory.sample(t)[0][:, panda.cols]
    v = np.diff(q, axis=0) / dt
    a = np.diff(v, axis=0) / dt
    lim = panda.limits
    assert np.all(np.abs(v) <= lim.vmax * 0.5 * (1 + 1e-3))  # speed 0.5 of the limits
    assert np.all(np.abs(a) <= lim.amax * 0.5 * (1 + 1e-2))
    assert np.all(q >= lim.lower) and np.all(q <= lim.upper)


def test_the_line_stays_within_a_micrometre_of_the_straight_line_and_stops_exactly(five, panda):
    plan, _ = five
    above, down = plan.trajectory.segments[1], plan.trajectory.segments[2]
    t = np.linspace(above.t1, down.t1, 400)  # after the blend's overlap, to the stop
    q = plan.trajectory.sample(t)[0]
    p = np.array([panda.pose(x, 9)[:3, 3] for x in q])
    a, b = p[0], pose_matrix([450, 100, 341])[:3, 3]
    u = (b - a) / np.linalg.norm(b - a)
    dev = np.linalg.norm((p - a) - np.outer((p - a) @ u, u), axis=1)
    assert dev.max() < 1e-6
    # the stop at "down": its pose within 0.1 mm and 0.1 degree (the IK's tolerance is far below)
    T = panda.pose(plan.trajectory.sample([down.t1])[0][0], 9)
    goal = pose_matrix(FIVE["waypoints"][2]["pose"]["xyz"], [180, 0, 0])
    assert np.linalg.norm(T[:3, 3] - goal[:3, 3]) < 1e-4
    angle = math.acos(np.clip((np.trace(T[:3, :3].T @ goal[:3, :3]) - 1) / 2, -1, 1))
    assert math.degrees(angle) < 0.1


def test_the_grasped_box_moves_with_the_tool(five, panda):
    plan, _ = five
    end = plan.trajectory.duration
    q_end = plan.trajectory.sample([end])[0][0]
    box = plan.object_pose("box1", end, q_end)
    # box0 relative to the hand at the grasp = its file pose relative to the "down" pose
    offset = np.linalg.inv(pose_matrix([450, 100, 341], [180, 0, 0])) @ pose_matrix([450, 100, 321])
    assert np.allclose(box, panda.pose(q_end, 9) @ offset, atol=1e-6)
    assert np.linalg.norm(box[:3, 3] - [0.45, 0.1, 0.321]) > 0.05  # it has moved away


def test_a_waypoint_inside_the_table_is_a_collision_named_with_the_obstacle(panda):
    data = copy.deepcopy(FIVE)
    data["waypoints"][2]["pose"] = {"link": "9", "xyz": [450, 0, 250], "rpy": [180, 0, 0]}
    data["waypoints"][2]["name"] = "inside"
    report = check_plan(plan_task(task(data), panda))
    assert not report.feasible
    msgs = [str(p) for p in report.problems]
    assert any("waypoint 3 'inside': collision: collision with obstacle 1" in m for m in msgs), msgs
    assert report.segments[2].clearance < 0


def test_a_line_through_the_wrist_singularity_is_named():
    puma = robot("puma560")
    data = {"format": "cinegen-task/1", "speed": 0.5, "waypoints": [
        {"name": "a", "joints": {"joint1": 0, "joint2": -45, "joint3": -45, "joint4": 0, "joint5": 30, "joint6": 0}},
        {"name": "flip", "move": "line", "joints": {"joint5": -30}}]}
    report = check_plan(plan_task(task(data), puma))
    sing = [p for p in report.problems if p.kind == "singular"]
    assert sing and sing[0].name == "flip" and sing[0].waypoint == 1
    # the truth: the Puma's wrist is singular at q5 = 0, which the line's IK passes
    plan = report.plan
    q5 = plan.trajectory.segments[1].path.Q[:, 4]
    assert q5.min() < 0 < q5.max()
    assert report.segments[1].sigma_min < 1e-3


def test_a_line_out_of_reach_leaves_the_workspace(panda):
    data = copy.deepcopy(FIVE)
    data["waypoints"][2]["pose"] = {"link": "9", "xyz": [1500, 100, 440], "rpy": [180, 0, 0]}
    report = check_plan(plan_task(task(data), panda))
    p = [p for p in report.problems if p.waypoint == 2]
    assert p and p[0].kind in ("line", "singular")
    frac = float(str(p[0]).split(" at ")[1].split(" %")[0])
    # the Panda reaches at most ~855 mm from its shoulder: the line (from 450 to 1500 mm in x) fails before 50 %
    assert 0 < frac < 50


def test_unreachable_pose_and_joint_limits_are_named(panda):
    data = copy.deepcopy(FIVE)
    data["waypoints"][1]["pose"]["xyz"] = [2000, 0, 0]
    data["waypoints"][4]["joints"] = {"joint4": 10}
    plan = plan_task(task(data), panda)
    msgs = [str(p) for p in plan.problems]
    assert any(m.startswith("waypoint 2 'above': unreachable") for m in msgs), msgs
    assert any(m.startswith("waypoint 5 'away': joint limit: joint4 = 10°") for m in msgs), msgs


def test_unknown_names_are_errors_naming_the_waypoint(panda):
    data = copy.deepcopy(FIVE)
    data["waypoints"][4]["joints"] = {"elbow": 3}
    with pytest.raises(TaskError, match=r"waypoint 5 'away': joints.elbow: robot 'panda' has no joint 'elbow'"):
        plan_task(task(data), panda)
    data = copy.deepcopy(FIVE)
    data["waypoints"][3]["object"] = "cup"
    with pytest.raises(TaskError, match=r"waypoint 4 'grab': object 'cup' is neither"):
        plan_task(task(data), panda)


def test_minidelta_platform_lines_keep_the_loops_closed():
    from task_helpers import ROBOTS
    from cinegen_app.tasks import load_task
    delta = robot("minidelta")
    plan = plan_task(load_task(ROBOTS / "tasks" / "minidelta-square.task.json"), delta)
    report = check_plan(plan, collisions=False)
    assert report.feasible, report.problems
    seg = plan.trajectory.segments[1]  # centre -> a, a line of the platform (node 30)
    t = np.linspace(seg.t0, seg.t1, 50)
    Q = plan.trajectory.sample(t)[0]
    P = np.array([delta.pose(q, 30)[:3, 3] for q in Q])
    a, b = np.array([0, 0, -0.22]), np.array([0.04, 0.04, -0.22])
    u = (b - a) / np.linalg.norm(b - a)
    assert np.max(np.linalg.norm((P - a) - np.outer((P - a) @ u, u), axis=1)) < 1e-4
    assert max(delta.kin.loop_error(q) for q in Q) < 1e-6  # the spline between closed IK nodes stays closed
    # the link commands the three motors; their limits hold by finite differences
    q = plan.trajectory.sample(np.arange(0, plan.trajectory.duration, 1e-3))[0][:, delta.cols]
    v = np.diff(q, axis=0) / 1e-3
    assert np.all(np.abs(v) <= delta.limits.vmax * 0.5 * (1 + 1e-3))
