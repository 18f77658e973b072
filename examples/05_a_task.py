"""Check a task in simulation, as `cinegen task check` does, through the Python API.

Loads the pick-and-place `robots/tasks/panda-pick.task.json` (docs/tasks.md), plans it on
`robots/panda-table.raff` (the Panda with a box on the table) and checks every sample of the
trajectory: joint limits, collisions (the grasped box included), the singularity margin, the
straight-line moves. Then it builds a variant in code whose "down" waypoint is 50 mm lower,
the hand below the top of the table box (z = 300 mm): the check names the collision. Per
segment it prints what `cinegen task check` prints (duration, σ_min, clearance, limits used,
line deviation).

Run from the repository root:

    .venv/bin/python examples/05_a_task.py
"""

from __future__ import annotations

import dataclasses

from cinegen_app.tasks import check_plan, load_task, load_task_robot, plan_task

ROBOT_FILE = "robots/panda-table.raff"


def check(task, title: str) -> None:
    robot, obstacles = load_task_robot(ROBOT_FILE, task)  # the task's robot and the file's obstacles
    plan = plan_task(task, robot, None, obstacles)  # from home; IK of the poses, time law
    report = check_plan(plan)  # every sample at 100 Hz
    print(f"{title}: {len(report.segments)} segments, cycle time {report.cycle_time:.2f} s, "
          f"{report.samples} samples checked, {'feasible' if report.feasible else 'INFEASIBLE'}")
    for s in report.segments:
        clear = "—" if s.clearance == float("inf") else f"{s.clearance * 1000:.1f} mm"
        sigma = "—" if s.sigma_min == float("inf") else f"{s.sigma_min:.3f}"
        line = "" if s.line_error is None else f", line {s.line_error * 1000:.2f} mm"
        print(f"  segment {s.index + 1} {s.name!r} ({s.move}): {s.duration:.2f} s, σ_min {sigma}, "
              f"clearance {clear}, limits {s.limit_fraction * 100:.0f}%{line}"
              f"{'' if not s.problems else ' — ' + '; '.join(p.kind for p in s.problems)}")
    for p in report.problems:
        print(f"  problem: {p}")


def main() -> None:
    task = load_task("robots/tasks/panda-pick.task.json")
    print(f"task {task.source}: {len(task.waypoints)} waypoints, speed {task.speed}, "
          f"objects {list(task.objects)}")
    check(task, "as written")

    # The same task with "down" 50 mm lower: the hand's TCP (frame 9) below the table box's top.
    k = next(i for i, w in enumerate(task.waypoints) if w.name == "down")
    down = task.waypoints[k]
    x, y, z = down.pose.xyz
    lowered = dataclasses.replace(down, pose=dataclasses.replace(down.pose, xyz=(x, y, z - 50.0)))
    variant = dataclasses.replace(task, waypoints=[*task.waypoints[:k], lowered, *task.waypoints[k + 1:]])
    check(variant, f"with 'down' at z = {z - 50.0:.0f} mm")


if __name__ == "__main__":
    main()
