"""`cinegen task check|run|export`: a task file checked in simulation, run on a robot, or sampled to a file."""

from __future__ import annotations

import csv
import json
import math
import signal
import sys
import time
from pathlib import Path

import numpy as np

from ..tasks.format import Task, TaskError, load_task

__all__ = ["add_arguments", "main", "format_report"]


def add_arguments(sub) -> None:
    """The `task` subcommand and its three actions on the CLI's subparsers."""
    from ..robot.factory import add_driver_arguments
    t = sub.add_parser("task", help="check a task file in simulation, run it on a robot, or export its trajectory")
    acts = t.add_subparsers(dest="action", required=True)
    c = acts.add_parser("check", help="per segment: duration, smallest σ_min, clearance, limits used; exit 1 when infeasible")
    c.add_argument("robot", help="robot file (.raff, .urdf, .xacro)")
    c.add_argument("task", help="TASK.task.json")
    c.add_argument("more", nargs="*", metavar="ROBOT2", help="further robot files, compared side by side")
    r = acts.add_parser("run", help="execute the task on a robot through the robot link (no browser)")
    r.add_argument("robot")
    r.add_argument("task")
    add_driver_arguments(r)
    r.set_defaults(driver="sim")
    r.add_argument("--connect-timeout", type=float, default=10.0, help="s to wait for the robot's state (default 10)")
    x = acts.add_parser("export", help="write the sampled joint trajectory (time, positions, velocities)")
    x.add_argument("robot")
    x.add_argument("task")
    x.add_argument("-o", "--output", required=True, help="OUT.csv or OUT.json")
    x.add_argument("--rate", type=float, default=100.0, help="samples per second (default: the command rate, 100)")
    for p in (c, r, x):
        p.add_argument("--xacro-arg", action="append", default=[], metavar="NAME:=VALUE")
        p.add_argument("--package-path", action="append", default=[], metavar="DIR")


def _plan(robot_path: str, task: Task, xacro, q_current=None):
    from ..tasks.plan import plan_task
    from ..tasks.robot import load_task_robot

    robot, obstacles = load_task_robot(robot_path, task, xacro)
    return plan_task(task, robot, q_current, obstacles)


def _fmt(v, unit="", scale=1.0, digits=3):
    if v is None or (isinstance(v, float) and math.isinf(v)):
        return "—"
    return f"{v * scale:.{digits}f}{unit}"


def format_report(reports: list, labels: list[str]) -> str:
    """The per-segment table of one or several robots' CheckReports, side by side."""
    lines = []
    head = f"{'segment':<28}"
    for lab in labels:
        head += f" | {lab[:46]:<46}"
    lines.append(head)
    sub = f"{'':<28}" + "".join(f" | {'time':>7} {'σ_min':>7} {'clear':>9} {'limits':>7} {'line':>8}" for _ in labels)
    lines.append(sub)
    n = max(len(r.segments) for r in reports)
    for i in range(n):
        first = next(r.segments[i] for r in reports if i < len(r.segments))
        row = f"{i + 1:>2} {first.name[:16]:<16} {first.move:<8}"
        for r in reports:
            if i >= len(r.segments):
                row += f" | {'':46}"
                continue
            s = r.segments[i]
            mark = " !" if s.problems else ""
            row += (f" | {_fmt(s.duration, 's', 1, 2):>7} {_fmt(s.sigma_min, '', 1, 3):>7} "
                    f"{_fmt(s.clearance, 'mm', 1000, 1):>9} {_fmt(s.limit_fraction, '%', 100, 0):>7} "
                    f"{_fmt(s.line_error, 'mm', 1000, 2):>8}{mark}")
        lines.append(row)
    lines.append(f"{'cycle time':<28}" + "".join(f" | {r.cycle_time:>7.2f}s{'':38}" for r in reports))
    for lab, r in zip(labels, reports):
        if r.problems:
            lines.append(f"{lab}: {len(r.problems)} problem(s)")
            lines.extend(f"  {p}" for p in r.problems)
        else:
            lines.append(f"{lab}: feasible")
    return "\n".join(lines)


def check_main(args) -> int:
    from ..loading import parse_xacro_args
    from ..raff.errors import RaffError
    from ..tasks.check import check_plan
    try:
        task = load_task(args.task)
        xacro = parse_xacro_args(args.xacro_arg)
        reports, labels = [], []
        for path in [args.robot, *args.more]:
            plan = _plan(path, task, xacro)
            for w in plan.warnings:
                print(f"warning: {w}", file=sys.stderr)
            reports.append(check_plan(plan))
            labels.append(f"{Path(path).name} ({plan.robot.name})")
    except (TaskError, RaffError, OSError) as exc:
        print(f"cinegen task check: {exc}", file=sys.stderr)
        return 2
    print(format_report(reports, labels))
    return 0 if all(r.feasible for r in reports) else 1


def export_main(args) -> int:
    from ..loading import parse_xacro_args
    from ..raff.errors import RaffError
    out = Path(args.output)
    if out.suffix.lower() not in (".csv", ".json"):
        print(f"cinegen task export: -o {out}: write a .csv or a .json file", file=sys.stderr)
        return 2
    if not args.rate > 0:
        print("cinegen task export: --rate must be > 0", file=sys.stderr)
        return 2
    try:
        task = load_task(args.task)
        plan = _plan(args.robot, task, parse_xacro_args(args.xacro_arg))
    except (TaskError, RaffError, OSError) as exc:
        print(f"cinegen task export: {exc}", file=sys.stderr)
        return 2
    for p in plan.problems:
        print(f"warning: {p}", file=sys.stderr)
    write_trajectory(plan, out, args.rate)
    print(f"{out}: {plan.trajectory.times(args.rate).size} samples at {args.rate:g} Hz, "
          f"{plan.trajectory.duration:.3f} s")
    return 0


def write_trajectory(plan, out: Path, rate: float) -> None:
    """time (s), then per joint position and velocity, SI (rad, rad/s; m, m/s) like the robot link."""
    t = plan.trajectory.times(rate)
    Q, QD, _ = plan.trajectory.sample(t)
    cols, names = plan.robot.cols, plan.robot.limits.names
    Q, QD = Q[:, cols], QD[:, cols]
    if out.suffix.lower() == ".json":
        out.write_text(json.dumps({"robot": plan.robot.name, "rate": rate, "joints": names,
                                   "time": t.tolist(), "position": Q.tolist(), "velocity": QD.tolist()}))
        return
    with out.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["time"] + [f"{n}.position" for n in names] + [f"{n}.velocity" for n in names])
        for k in range(t.size):
            w.writerow([f"{t[k]:.6f}"] + [f"{v:.9g}" for v in Q[k]] + [f"{v:.9g}" for v in QD[k]])


def run_main(args) -> int:
    from ..loading import parse_xacro_args
    from ..raff.errors import RaffError
    from ..robot.factory import make_link
    from ..tasks.check import check_plan
    from ..tasks.plan import plan_task
    from ..tasks.run import TaskRunner
    try:
        task = load_task(args.task)
        from ..tasks.robot import load_task_robot

        robot, obstacles = load_task_robot(args.robot, task, parse_xacro_args(args.xacro_arg))
    except (TaskError, RaffError, OSError) as exc:
        print(f"cinegen task run: {exc}", file=sys.stderr)
        return 2
    home = robot.home()

    def say(kind: str, detail: str) -> None:
        print(f"{time.time():.6f} {kind}{': ' + detail if detail else ''}", flush=True)

    link = make_link(args, robot.name, robot.limits, initial=home[robot.cols], on_event=say)
    link.start()
    interrupted = {"yes": False}

    def on_int(*_):
        interrupted["yes"] = True
    old = signal.signal(signal.SIGINT, on_int)
    try:
        t_end = time.monotonic() + args.connect_timeout
        while link.link != "ok":
            if time.monotonic() > t_end or interrupted["yes"]:
                print(f"cinegen task run: no measured state from robot {robot.name!r} within "
                      f"{args.connect_timeout:g} s", file=sys.stderr)
                return 1
            time.sleep(0.01)
        measured = link.initial_q()
        q0 = home.copy()
        q0[robot.cols] = measured
        if robot.loops:
            q0 = robot.close_loops(q0).q
        plan = plan_task(task, robot, q0, obstacles)
        for w in plan.warnings:
            print(f"warning: {w}", file=sys.stderr)
        report = check_plan(plan)
        if not report.feasible:
            print("cinegen task run: the task is not feasible:", file=sys.stderr)
            for p in report.problems:
                print(f"  {p}", file=sys.stderr)
            return 1
        runner = TaskRunner(plan, link, on_event=lambda kind, detail: print(
            f"{runner.event_stamp:.6f} {kind}{': ' + detail if detail else ''}", flush=True))
        if not link.enable(True):
            print("cinegen task run: cannot enable motion", file=sys.stderr)
            return 1
        runner.start()
        while True:
            state = runner.run_until_done(timeout=0.2)
            if state in ("done", "stopped") or interrupted["yes"]:
                break
        if interrupted["yes"]:
            runner.abort("Ctrl-C")
            print("cinegen task run: stopped (Ctrl-C)", file=sys.stderr)
            return 1
        if state != "done":
            return 1
        # the last waypoint reached: the measured robot has arrived and stands still
        final = runner._final
        tol = np.where(robot.limits.revolute, math.radians(0.01), 1e-5)
        t_end = time.monotonic() + 10.0
        while time.monotonic() < t_end:
            m = link.driver.measured()
            if m is not None and np.all(np.abs(m.position - final) <= tol) and np.all(np.abs(m.velocity) <= tol):
                break
            time.sleep(0.01)
        qf = q0.copy()
        qf[robot.cols] = link.driver.measured().position
        if robot.loops:
            qf = robot.close_loops(qf).q
        T = robot.pose(qf)
        print(f"reached {task.waypoints[-1].name!r}: node {robot.tool} at "
              f"{np.round(T[:3, 3] * 1000, 3).tolist()} mm; joints {robot.joints_file(qf)}", flush=True)
        for g in plan.grasps:
            P = plan.object_pose(g.object, plan.trajectory.duration, qf)
            print(f"object {g.object} at {np.round(P[:3, 3] * 1000, 3).tolist()} mm", flush=True)
        return 0
    finally:
        signal.signal(signal.SIGINT, old)
        link.target_source = None
        link.stop_and_close()


def main(args) -> int:
    return {"check": check_main, "run": run_main, "export": export_main}[args.action](args)
