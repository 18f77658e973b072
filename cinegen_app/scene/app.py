"""The viser app: composes the live robots, camera, GUI panels, publisher and file watcher on one server.

`App(server, sources, rate)` shows the robots of the first source. Its parts:

- `LiveRobot` (live.py): per robot its kinematics, engine, sensors, `RobotView` (robot_view.py)
  and `ConstraintSet` (constraints.py); warning levels and singularity in status.py;
- `Camera` (camera.py): grid, initial camera, base_R_camera for camera-frame sensors;
- `Panels` (panels.py, device_panel.py, plots_panel.py): the GUI, refreshed by the GUI thread;
  long operations (loading, solver warm-up, reload) show their progress (progress.py);
- `Publisher` (publisher.py): the display-rate pose thread (fast setters in viser_private.py);
- `FileWatcher` (reload.py): live reload of the shown file; placement.py places its robots.

Scene tree (documented in docs/scene.md; the e2e client relies on it):

    /grid
    /robots/<robot>                 frame: the robot's placement in the world (offset along y)
    /robots/<robot>/base, /links/<id>, ...   its RobotView
    /robots/<robot>/gizmos/<id>     its constraints' transform controls
    /robots/<robot>/measured/...    the measured robot (with a robot link, ghost.py)

With `links` ({RAFF robot name: RobotLink}, `cinegen serve --driver ...`) each of those
robots gets a `Teleop` (teleop.py: engine q -> command, measured q -> engine), a `Ghost`
(ghost.py) and a row in the Robot panel (robot_panel.py); without, nothing of that exists.
"""

from __future__ import annotations

import logging
import threading
import time
from typing import Iterator

import viser

from ..engine.types import ENGINE_KINDS
from ..record.recorder import RecordError
from ..record.session import DEFAULT_DIRECTORY, SessionRecorder
from .drawing.camera import Camera
from .constraints import Constraint
from .history import History
from .jog import Jogger
from .live import LiveRobot
from .panels.core import GUI_RATE_HZ, Panels
from ..geometry.placement import place
from .panels.plots_panel import PlotsPanel
from .progress import progress
from .drawing.publisher import Publisher
from .panels.recording_panel import RecordingPanel, attach_robot
from .reload import FileWatcher, Source
from .drawing.robot_view import safe_name

__all__ = ["App", "Source", "LiveRobot", "Constraint", "safe_name"]

log = logging.getLogger(__name__)


class App:
    """Everything on one viser server: sources, live robots, GUI, publisher, file watcher."""

    def __init__(self, server: viser.ViserServer, sources: list[Source], rate: float = 500.0,
                 watch: bool = True, record_dir: str | None = None, record_format: str = "json",
                 record_on_start: bool = False, links: dict | None = None, deadman_button=None,
                 engine: str = "thread"):
        if not sources:
            raise ValueError("no robot to show")
        self.server = server
        self.sources = sources
        self.rate = rate
        if engine not in ENGINE_KINDS:
            raise ValueError(f"engine must be one of {ENGINE_KINDS}, not {engine!r}")
        self.engine_kind = engine  # "process": each robot's engine in a process of its own
        self.watch = watch
        self.robots: list[LiveRobot] = []
        self.current: Source | None = None
        self.changed = threading.Event()  # something must be published
        self.urgent = threading.Event()  # ... and it answers an operator's input: at once
        self.stop_event = threading.Event()
        self.build_lock = threading.RLock()  # the robots are not rebuilt while held
        self.notes: list[str] = []  # load problems of the shown file (shown as warnings)
        self.rejected = 0  # client poses rejected since start
        self.show_frames = False
        self.show_meshes = True
        self.show_geom = True
        self.reload_error: str | None = None
        self._threads: list[threading.Thread] = []
        self._closed = False
        self.links = dict(links or {})  # RAFF robot name -> RobotLink (started by the caller)
        for src in sources:
            src.stamp()
        # undo / redo of the poses and jogging (history.py, jog.py; their GUI in drive_panel.py)
        self.history = History(lambda: list(self.robots), self.changed)
        self.jogger = Jogger(lambda: list(self.robots), self.changed)
        self.jogger.on_start = lambda r: self.history.checkpoint("jog", [r])
        self.camera = Camera(server, self._all_sensors)
        self.camera.setup()
        self.panels = Panels(self)
        self.panels.build()
        from .panels.drive_panel import DrivePanel
        self.panels.drive = self.panels.add(DrivePanel(self))  # jog, gizmo options, undo (Drive tab)
        self.plots_panel = self.panels.add(PlotsPanel(self))  # "Plots", after "Devices"
        self.plots = self.plots_panel.plots
        # the session recorder (recording_panel.py): the "Recording" panel, hooks per robot
        self.recording = SessionRecorder(record_dir or DEFAULT_DIRECTORY, record_format,
                                         on_error=self._record_error)
        self.recording_panel = self.panels.add(RecordingPanel(self, self.recording))
        # record_on_start (`cinegen serve --record`): the first robots' engines start recorded;
        # a RecordError is kept in record_start_error
        self._record_pending = record_on_start
        self.record_start_error: Exception | None = None
        if self.links:
            from .panels.robot_panel import RobotPanel
            self.panels.robot = self.panels.add(RobotPanel(self, deadman_button))
        self.publisher = Publisher(server, self.changed, self.stop_event, self.build_lock,
                                   lambda: [r.publish for r in self.robots], urgent=self.urgent)
        from .panels.obstacle_panel import CollisionPanel
        from .panels.singularity_view import SingularityAheadPanel
        self.panels.collision = self.panels.add(CollisionPanel(self))
        self.panels.singularity_ahead = self.panels.add(SingularityAheadPanel(self))
        from .panels.task_panel import TaskPanel
        self.panels.task = self.panels.add(TaskPanel(self))  # the "Task" folder (docs/tasks.md)
        self.select(sources[0])
        self._start_threads()
        self.plots_panel.start()

    # -- hooks ------------------------------------------------------------------------------
    def allow(self, client_id: int | None, action: str, node: int | None = None) -> bool:
        """Whether client `client_id` may do `action` ("gizmo", "click", "joint", "constraint",
        "device", "select", "reset", "free", "record", "robot" = Enable motion on) on `node`;
        every client can, until operator roles say otherwise (override or replace this method).
        Stop is never asked: anyone may stop a robot."""
        return True

    def stop_all_robots(self) -> None:
        """The Stop behaviour on every robot link (decelerate within the limits, Enable motion
        off, latched); e.g. when the controlling operator changes."""
        for link in list(self.links.values()):
            link.stop()

    def on_robot_event(self, robot: str, kind: str, detail: str) -> None:
        """A robot-link event (link thread): to the session recording when one is attached
        (`self.recording.event(kind, robot=..., detail=...)`)."""
        rec = getattr(self, "recording", None)
        if rec is not None and hasattr(rec, "event"):
            rec.event(kind, robot=robot, detail=detail)

    def _all_sensors(self) -> Iterator:
        for r in list(self.robots):
            yield from r.sensors.values()

    def _wire(self, r: LiveRobot) -> None:
        """Connect a new robot's constraint events to the GUI and the hooks."""
        cs = r.constraints
        cs.allow = lambda client_id, action, node: self.allow(client_id, action, node)
        cs.on_change = lambda: self.panels.constraints.rebuild_robot(r)
        cs.on_choice = self.panels.constraints.show_choice
        cs.on_drag_start = lambda c: self.history.checkpoint("drag", [r])

        def rejected() -> None:
            self.rejected += 1
        cs.on_reject = rejected
        attach_robot(self.recording, r)

    def _record_error(self, message: str) -> None:
        """The recorder's write error (its thread): shown in the Recording panel."""
        self.recording_panel.on_error(message)

    def start_recording(self):
        """Start recording the robots shown (`cinegen serve --record`); RecordError when it cannot."""
        return self.recording_panel.start()

    # -- robots -----------------------------------------------------------------------------
    def select(self, src: Source) -> None:
        """Show the robots of `src` (parse it if needed); on error keep what is shown."""
        with self.build_lock, progress(self.server, f"Loading {src.label}"):
            try:
                doc = src.doc if src.doc is not None else (src.parse() if src.path is not None else None)
            except Exception as exc:
                self.show_error(str(exc))
                self.panels.controls.show_current()
                return
            self.show_error(None)
            try:
                self._rebuild(doc)
            except Exception as exc:  # e.g. a loop that cannot close: the old robot is kept
                log.warning("cannot show %s: %s", src.label, exc)
                self.show_error(str(exc))
                self.panels.controls.show_current()
                return
            self.current = src
            self.panels.controls.show_current()

    def _rebuild(self, doc) -> None:
        """Replace the shown robots by those of `doc`. Raises (with the old robots still
        shown) when the file has no robot or a robot cannot be assembled (KinematicsError)."""
        robots = list(doc.robots.values())
        if not robots:
            raise ValueError(f"{doc.source}: no robot in the file")
        placements = place(robots)
        # every robot assembled (place() above): only now take the old ones down
        old = self.robots
        self.robots = []
        for r in old:
            r.close()
            r.remove_nodes()
        self.notes = list(getattr(doc, "warnings", ()))  # the loader's (e.g. a missing URDF mesh)
        self.recording.clear_robots()
        several = len(placements) > 1
        new = []
        with self.server.atomic():
            for p in placements:
                prefix = f"{safe_name(p.robot.name)} " if several else ""
                r = LiveRobot(self.server, doc, p.robot, p.offset, prefix, p.extent, self.rate,
                              self.changed, self.notes, self.urgent, engine=self.engine_kind)
                self._wire(r)
                r.build()
                r.view.apply_visibility(self.show_frames, self.show_meshes, self.show_geom)
                self._link_robot(r)
                new.append(r)
        self.robots = new
        self.camera.resend()  # the new serial sensors get the latest camera
        self.camera.frame(new)
        self.panels.rebuild()
        if self._record_pending:  # before the engines start: the file holds every step
            self._record_pending = False
            try:
                self.start_recording()
            except RecordError as exc:
                self.record_start_error = exc
        with progress(self.server, "Preparing the solver", total=len(new)) as prog:
            for k, r in enumerate(new):
                prog.update(k, text=r.robot.name)
                # warm up (compiles the solver kernels on first use) before the thread starts
                r.engine.warmup()  # left out of the engine statistics
                r.singularity()
                if r.teleop is not None:
                    r.teleop.bind()  # the commanded robot starts at the measured joints
                r.start()
        self.history.clear()  # the steps were of the robots taken down
        self.jogger.end()
        self.server.flush()
        if self.notes:
            self.show_error("\n".join(f"- {n}" for n in self.notes[:10]), title="Warnings")

    def _link_robot(self, r: LiveRobot) -> None:
        """Give a new live robot with a robot link its Teleop and Ghost (inside atomic())."""
        link = self.links.get(r.robot.name)
        if link is None:
            return
        from .drawing.ghost import Ghost
        from .teleop import Teleop
        r.teleop = Teleop(self, r, link)
        r.ghost = Ghost(self, r, link)
        r.ghost.build()

    def robot(self, robot_name: str) -> LiveRobot:
        for r in self.robots:
            if r.name == robot_name or r.robot.name == robot_name:
                return r
        raise KeyError(robot_name)

    def show_error(self, text: str | None, title: str = "Error") -> None:
        if text:
            self.reload_error = text if title == "Error" else self.reload_error
            if title == "Error" and getattr(self, "recording", None) is not None:
                self.recording.event("error", message=text[:500])
        else:
            self.reload_error = None
        self.panels.controls.show_error(text, title)

    def apply_visibility(self) -> None:
        for r in list(self.robots):
            r.view.apply_visibility(self.show_frames, self.show_meshes, self.show_geom)
            if r.ghost is not None:
                r.ghost.apply_visibility(self.show_meshes, self.show_geom)

    def reload(self, src: Source | None = None) -> bool:
        """Re-read a source; on error show it and keep the robot shown. True when rebuilt."""
        src = src or self.current
        if src is None or src.path is None:
            return False
        with self.build_lock, progress(self.server, f"Reloading {src.label}"):
            try:
                src.mtime = src.path.stat().st_mtime
                doc = src.load()
            except Exception as exc:
                log.warning("reload %s: %s", src.path, exc)
                self.show_error(str(exc))
                return False
            if src is self.current:
                self.show_error(None)
                try:
                    self._rebuild(doc)
                except Exception as exc:  # e.g. a loop that cannot close: the old robot is kept
                    log.warning("reload %s: %s", src.path, exc)
                    self.show_error(str(exc))
                    return False
                self.recording.event("reload", file=src.path.name, robots=[r.robot.name for r in self.robots])
            src.doc = doc
            return True

    # -- per frame (also called by tests) ---------------------------------------------------
    def publish_once(self) -> int:
        """One batch of the poses that moved, then flush; returns how many nodes were set."""
        return self.publisher.publish_once()

    def update_warnings(self, now: float) -> None:
        for r in list(self.robots):
            r.update_warnings(now)

    def update_gui(self) -> None:
        """Warnings and every GUI-rate panel now (the GUI thread does this at its rates)."""
        now = time.monotonic()
        self.update_warnings(now)
        self.panels.refresh(now, GUI_RATE_HZ)

    # -- threads ----------------------------------------------------------------------------
    def _start_threads(self) -> None:
        self._threads.append(threading.Thread(target=self.publisher.run, name="cinegen-publisher", daemon=True))
        self._threads.append(threading.Thread(target=self.jogger.run, args=(self.stop_event,),
                                              name="cinegen-jog", daemon=True))
        self._threads.append(threading.Thread(target=self.panels.run, args=(self.stop_event,),
                                              name="cinegen-gui", daemon=True))
        if self.watch:
            watcher = FileWatcher(lambda: self.current, self.reload, self.stop_event)
            self._threads.append(threading.Thread(target=watcher.run, name="cinegen-watch", daemon=True))
        for t in self._threads:
            t.start()

    def close(self) -> None:
        """Stop threads and engines, close sensors (idempotent)."""
        if self._closed:
            return
        self._closed = True
        self.stop_event.set()
        self.changed.set()
        self.plots_panel.close()
        for t in self._threads:
            t.join(timeout=3.0)
        for r in self.robots:
            r.close()
        self.recording_panel.stop()  # after the engines: their last steps are in the file
