"""The "Task" folder: waypoints posed with the commanded robot, checked in simulation,
previewed on the commanded robot, executed through the robot link (tasks/, docs/tasks.md).

    Add waypoint   the commanded robot's current joints as a new waypoint (after the selected one)
    Waypoint       the selected waypoint; Name, Move (joint | line), Blend (mm) edit it;
                   Up, Down, Duplicate, Delete
    list           every waypoint, infeasible ones red with their reason
    Check          plan + simulation check (limits, collisions, singularity, line IK)
    Preview        plays the trajectory at real speed on the commanded robot (Preview time slider);
                   the tool path drawn as a line under /robots/<robot>/task, infeasible segments red
    Execute        streams the checked trajectory through the robot link (only while Enable motion is on)
    Pause          pauses / resumes the preview or the execution
    Task file, Save task, Load task   the `*.task.json` file on the server

Execution goes through `tasks.run.TaskRunner`: the link's shaper, Stop, watchdog and deadman
stay in charge; the commanded robot follows the executed trajectory and the ghost the measured one.
"""

from __future__ import annotations

import copy
import logging
import threading
import time
from typing import TYPE_CHECKING

import numpy as np
import viser

from ...tasks.format import Task, TaskError, Waypoint, load_task, save_task
from .base import Panel

if TYPE_CHECKING:
    from .host import PanelHost

log = logging.getLogger(__name__)

#: preview / execution display rate (Hz)
PLAY_HZ = 30.0
PATH_OK = (40, 160, 255)
PATH_BAD = (230, 30, 30)


class TaskPanel(Panel):
    rate_hz = 5.0

    def __init__(self, app: PanelHost):
        super().__init__(app)
        self.task = Task(waypoints=[], speed=0.5)
        self.plan = None
        self.report = None
        self.runner = None
        self.playing = False  # preview
        self.paused = False
        self.message = ""
        self._lock = threading.RLock()
        self._path_handle: viser.LineSegmentsHandle | None = None
        self._object_handles: dict[str, viser.BoxHandle | viser.IcosphereHandle] = {}  # by task object name
        self._stop_play = threading.Event()
        self._play_thread: threading.Thread | None = None

    # ------------------------------------------------------------------ GUI
    def build(self) -> None:
        g = self.gui
        self.folder = g.add_folder("Task")  # open: it has the Task tab to itself
        with self.folder:
            self.status = g.add_markdown("no waypoints")
            self.add_btn = g.add_button("Add waypoint", hint="the commanded robot's current joints")
            self.select = g.add_dropdown("Waypoint", ["–"], initial_value="–")
            self.name = g.add_text("Name", "")
            self.move = g.add_dropdown("Move", ["joint", "line"], initial_value="joint")
            self.blend = g.add_number("Blend (mm)", 0.0, min=0.0, step=1.0)
            self.up = g.add_button("Up")
            self.down = g.add_button("Down")
            self.dup = g.add_button("Duplicate")
            self.delete = g.add_button("Delete")
            self.listing = g.add_markdown("")
            self.check_btn = g.add_button("Check")
            self.preview_btn = g.add_button("Preview")
            self.execute_btn = g.add_button("Execute", color="green")
            self.pause_btn = g.add_button("Pause")
            self.time = g.add_slider("Preview time (s)", 0.0, 1.0, 0.01, 0.0)
            self.file = g.add_text("Task file", "task.task.json")
            self.save_btn = g.add_button("Save task")
            self.load_btn = g.add_button("Load task")
        self._callbacks()

    def _callbacks(self) -> None:
        def on(handle: viser.GuiButtonHandle, fn, action="task"):
            @handle.on_click
            def _(event) -> None:
                if event.client_id is not None and not self.app.allow(event.client_id, action):
                    return
                try:
                    fn()
                except (TaskError, OSError, ValueError) as exc:
                    self.say(str(exc))
                except Exception as exc:  # a GUI callback never kills the app
                    log.exception("task panel")
                    self.say(f"error: {exc}")
        on(self.add_btn, self.add_waypoint)
        on(self.up, lambda: self.move_selected(-1))
        on(self.down, lambda: self.move_selected(+1))
        on(self.dup, self.duplicate)
        on(self.delete, self.delete_selected)
        on(self.check_btn, lambda: self.check())
        on(self.preview_btn, self.preview)
        on(self.execute_btn, self.execute, "robot")
        on(self.pause_btn, self.pause)
        on(self.save_btn, lambda: self.save(self.file.value))
        on(self.load_btn, lambda: self.load(self.file.value))

        @self.select.on_update
        def _(_e) -> None:
            self._show_selected()

        def edit(fn):
            def _(event) -> None:
                k = self._selected()
                if k is None or event.client_id is None:
                    return
                fn(self.task.waypoints[k])
                self._changed()
            return _
        self.name.on_update(edit(self._rename))
        self.move.on_update(edit(lambda w: setattr(w, "move", self.move.value) if not w.is_action else None))
        self.blend.on_update(edit(lambda w: setattr(w, "blend", max(0.0, float(self.blend.value)))))

        @self.time.on_update
        def _(event) -> None:
            if event.client_id is not None and self.plan is not None and not self.playing and self.runner is None:
                self._show_at(float(self.time.value))

    def _rename(self, w: Waypoint) -> None:
        new = str(self.name.value).strip()
        if new and all(o.name != new for o in self.task.waypoints if o is not w):
            w.name = new

    # ------------------------------------------------------------------ helpers
    def say(self, text: str) -> None:
        self.message = text
        self._refresh_status()

    def live(self):
        robots = list(self.app.robots)
        if not robots:
            raise ValueError("no robot shown")
        for r in robots:
            if self.task.robot in (r.robot.name, r.name):
                return r
        return robots[0]

    def task_robot(self):
        from ...tasks.robot import TaskRobot
        r = self.live()
        cached = getattr(r, "_task_robot", None)
        if cached is None:
            cached = r._task_robot = TaskRobot(r.robot, r.kin)
        return r, cached

    def _selected(self) -> int | None:
        names = [w.name for w in self.task.waypoints]
        v = self.select.value
        return names.index(v) if v in names else None

    def _changed(self, select: str | None = None) -> None:
        """The task was edited: the old plan no longer holds."""
        self.plan = self.report = None
        self._clear_path()
        names = [w.name for w in self.task.waypoints] or ["–"]
        cur = select if select is not None else self.select.value
        self.select.options = names
        self.select.value = cur if cur in names else names[-1]
        self._show_selected()
        self._refresh_list()

    def _show_selected(self) -> None:
        k = self._selected()
        if k is None:
            return
        w = self.task.waypoints[k]
        self.name.value = w.name
        self.move.value = w.move
        self.blend.value = float(w.blend)

    def _unique(self, base: str) -> str:
        names = {w.name for w in self.task.waypoints}
        if base not in names:
            return base
        i = 2
        while f"{base} {i}" in names:
            i += 1
        return f"{base} {i}"

    # ------------------------------------------------------------------ editing
    def add_waypoint(self) -> Waypoint:
        r, tr = self.task_robot()
        if self.task.robot is None:
            self.task.robot = r.robot.name
        q = np.asarray(r.engine.q, dtype=float)
        w = Waypoint(name=self._unique(f"wp{len(self.task.waypoints) + 1}"), joints=tr.joints_file(q))
        k = self._selected()
        at = len(self.task.waypoints) if k is None else k + 1
        self.task.waypoints.insert(at, w)
        self._changed(w.name)
        return w

    def move_selected(self, d: int) -> None:
        k = self._selected()
        if k is None or not 0 <= k + d < len(self.task.waypoints):
            return
        wps = self.task.waypoints
        wps[k], wps[k + d] = wps[k + d], wps[k]
        self._changed(wps[k + d].name)

    def duplicate(self) -> None:
        k = self._selected()
        if k is None:
            return
        w = copy.deepcopy(self.task.waypoints[k])
        w.name = self._unique(w.name)
        self.task.waypoints.insert(k + 1, w)
        self._changed(w.name)

    def delete_selected(self) -> None:
        k = self._selected()
        if k is None:
            return
        del self.task.waypoints[k]
        self._changed()

    def save(self, path: str) -> None:
        save_task(self.task, path)
        self.say(f"saved {path}")

    def load(self, path: str) -> None:
        self.task = load_task(path)
        self.file.value = str(path)
        self._changed(self.task.waypoints[0].name if self.task.waypoints else None)
        self.say(f"loaded {path}: {len(self.task.waypoints)} waypoints")

    # ------------------------------------------------------------------ check, preview, execute
    def check(self, q_start=None):
        """Plan from the commanded robot (or q_start) and run the simulation check; the report."""
        from ...tasks.check import check_plan
        from ...tasks.plan import plan_task
        if not self.task.waypoints:
            raise ValueError("add a waypoint first")
        r, tr = self.task_robot()
        q0 = np.asarray(r.engine.q if q_start is None else q_start, dtype=float)
        plan = plan_task(self.task, tr, q0, list(getattr(r.doc, "obstacles", [])))
        report = check_plan(plan)
        with self._lock:
            self.plan, self.report = plan, report
        self.time.max = max(0.01, round(plan.trajectory.duration, 2))
        self.time.value = 0.0
        self._draw_path()
        self._refresh_list()
        n = len(report.problems)
        self.say(f"checked: {'feasible' if not n else f'{n} problem(s)'}, cycle time {report.cycle_time:.2f} s")
        return report

    def preview(self) -> None:
        r = self.live()
        link = getattr(getattr(r, "teleop", None), "link", None)
        if link is not None and link.enabled:
            raise ValueError("switch Enable motion off to preview (the robot would follow)")
        if self.runner is not None:
            raise ValueError("a task is executing")
        self._stop_playing()
        if self.plan is None:
            self.check()
        q_back = np.asarray(r.engine.q, dtype=float).copy()
        self.playing, self.paused = True, False
        self._stop_play.clear()
        self._play_thread = threading.Thread(target=self._play, args=(r, q_back), name="cinegen-task-preview",
                                             daemon=True)
        self._play_thread.start()

    def _play(self, r, q_back) -> None:
        traj = self.plan.trajectory
        t, last = 0.0, time.monotonic()
        while not self._stop_play.is_set() and t <= traj.duration:
            now = time.monotonic()
            if not self.paused:
                t = min(t + (now - last), traj.duration + 1e-9)
            last = now
            self._show_at(min(t, traj.duration))
            self.time.value = round(min(t, traj.duration), 2)
            if t >= traj.duration:
                break
            self._stop_play.wait(1.0 / PLAY_HZ)
        time.sleep(0.3)
        r.engine.set_q(q_back)  # back where the commanded robot was: Execute starts there
        self.app.changed.set()
        self.playing = False
        self.say("preview done")

    def _stop_playing(self) -> None:
        self._stop_play.set()
        th = self._play_thread
        if th is not None:
            th.join(timeout=2.0)
        self._play_thread = None

    def _show_at(self, t: float) -> None:
        r = self.live()
        q = self.plan.trajectory.sample([t])[0][0]
        r.engine.set_q(q)
        self._draw_objects(r, self.plan, t, q)
        self.app.changed.set()

    def _draw_objects(self, r, plan, t: float, q) -> None:
        """The task's objects (boxes, spheres, capsules) where they are at task time t: a grasped
        one moves with the tool."""
        from ...rotations import matrix_to_quat_wxyz as matrix_to_quat
        for name, spec in plan.task.objects.items():
            T = plan.object_pose(name, t, q)
            h = self._object_handles.get(name)
            if h is None:
                path = f"{r.root}/task/objects/{name}"
                size = spec["size"]
                if spec["kind"] == "box":
                    h = self.app.server.scene.add_box(path, dimensions=tuple(size), color=(230, 150, 40))
                elif spec["kind"] == "sphere":
                    h = self.app.server.scene.add_icosphere(path, radius=size[0], color=(230, 150, 40))
                else:
                    h = self.app.server.scene.add_box(path, dimensions=(2 * size[1], 2 * size[1], size[0] + 2 * size[1]),
                                                      color=(230, 150, 40))
                self._object_handles[name] = h
            h.position = tuple(T[:3, 3])
            h.wxyz = tuple(matrix_to_quat(T[:3, :3]))

    def execute(self):
        from ...tasks.run import TaskRunner
        r = self.live()
        teleop = getattr(r, "teleop", None)
        if teleop is None:
            raise ValueError("no robot link: start the app with --driver sim|zenoh to execute")
        link = teleop.link
        if not link.enabled:
            raise ValueError("Execute needs Enable motion on")
        if self.runner is not None and self.runner.state in ("running", "paused"):
            raise ValueError("a task is executing")
        self._stop_playing()
        _, tr = self.task_robot()
        q0 = np.asarray(r.engine.q, dtype=float).copy()
        q0[tr.cols] = link.shaper.position  # from where the command is
        report = self.check(q0)
        if not report.feasible:
            raise ValueError(f"not executed: {len(report.problems)} problem(s) (red in the list)")
        rec = getattr(self.app, "recording", None)

        def on_event(kind: str, detail: str) -> None:  # recorded on /<robot>/task (docs/recording.md)
            if rec is not None:
                rec.task(r.robot.name, kind, detail=detail)
        runner = TaskRunner(self.plan, link, on_event=on_event)
        if rec is not None:
            from ...tasks.format import task_to_dict
            rec.task(r.robot.name, "task", task=task_to_dict(self.task))
        self.runner = runner
        runner.start()
        threading.Thread(target=self._follow, args=(r, runner), name="cinegen-task-execute", daemon=True).start()
        return runner

    def _follow(self, r, runner) -> None:
        """The commanded robot shows the executed trajectory; at the end it holds the last waypoint."""
        traj = runner.traj
        while True:
            state = runner.poll()
            q = traj.sample([runner.tau])[0][0]
            r.engine.set_q(q)
            self._draw_objects(r, runner.plan, runner.tau, q)
            self.app.changed.set()
            self.time.value = round(min(runner.tau, traj.duration), 2)
            if state in ("done", "stopped"):
                break
            time.sleep(1.0 / PLAY_HZ)
        runner.link.target_source = None
        if state == "stopped":
            m = runner.link.driver.measured()
            if m is not None:  # the command braked off the path: restart from the measured robot
                q = np.asarray(r.engine.q, dtype=float).copy()
                q[runner.cols] = m.position
                r.engine.resync(q)
        self.runner = None
        self.say(f"task {state}")

    def pause(self) -> None:
        if self.runner is not None:
            if self.runner.state == "paused":
                self.runner.resume()
            else:
                self.runner.pause()
        elif self.playing:
            self.paused = not self.paused

    # ------------------------------------------------------------------ drawing and text
    def _clear_path(self) -> None:
        for h in self._object_handles.values():
            try:
                h.remove()
            except Exception:
                pass
        self._object_handles = {}
        if self._path_handle is not None:
            try:
                self._path_handle.remove()
            except Exception:
                pass
            self._path_handle = None

    def _draw_path(self) -> None:
        plan, report = self.plan, self.report
        self._clear_path()
        if plan is None or not plan.trajectory.segments:
            return
        r = self.live()
        tr = plan.robot
        pts, cols = [], []
        bad = {p.segment for p in report.problems if p.segment >= 0}
        for i, seg in enumerate(plan.trajectory.segments):
            t = np.linspace(seg.t0, seg.t1, 24)
            Q = plan.trajectory.sample(t)[0]
            P = np.array([tr.pose(q, plan.tool_nodes[i])[:3, 3] for q in Q])
            colour = PATH_BAD if (i in bad or report.segments[i].problems) else PATH_OK
            for a, b in zip(P[:-1], P[1:]):
                pts.append((a, b))
                cols.append((colour, colour))
        self._draw_objects(r, plan, 0.0, plan.trajectory.q_start)
        self._path_handle = self.app.server.scene.add_line_segments(
            f"{r.root}/task/path", np.asarray(pts, dtype=np.float32), np.asarray(cols, dtype=np.uint8), thickness=4.0,
            thickness_units="screen")

    def _refresh_list(self) -> None:
        problems: dict[int, list[str]] = {}
        if self.report is not None:
            for p in self.report.problems:
                problems.setdefault(p.waypoint, []).append(f"{p.kind}: {p.detail}")
        lines = []
        for k, w in enumerate(self.task.waypoints):
            what = (f"{w.action} {w.object or ''}".strip() + (f" {w.s:g} s" if w.action == "wait" else "")
                    if w.is_action else f"{w.move}" + (f", blend {w.blend:g} mm" if w.blend else ""))
            if k in problems:
                lines.append(f"<span style='color:red'>🔴 {k + 1}. **{w.name}** ({what}): {'; '.join(problems[k])}</span>")
            else:
                mark = "🟢 " if self.report is not None else ""
                lines.append(f"{mark}{k + 1}. **{w.name}** ({what})")
        self.listing.content = "\n\n".join(lines) if lines else "_no waypoints: Add waypoint or Load task_"

    def _refresh_status(self) -> None:
        parts = [f"{len(self.task.waypoints)} waypoints"]
        if self.report is not None:
            parts.append(f"cycle {self.report.cycle_time:.2f} s")
        if self.runner is not None:
            parts.append(self.runner.progress())
        elif self.playing:
            parts.append("previewing" + (" (paused)" if self.paused else ""))
        text = " · ".join(parts)
        if self.message:
            text += f"\n\n{self.message}"
        self.status.content = text

    def rebuild(self) -> None:
        self._clear_path()
        self.plan = self.report = None
        self._refresh_list()

    def refresh(self, now: float) -> None:
        self._refresh_status()
