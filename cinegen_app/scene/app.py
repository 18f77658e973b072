"""The viser app: composes the live robots, camera, GUI panels, publisher and file watcher on one server.

`App(server, sources, rate)` shows the robots of the first source. Its parts:

- `LiveRobot` (live.py): per robot its kinematics, engine, sensors, `RobotView` (robot_view.py)
  and `ConstraintSet` (constraints.py); warning levels and singularity in status.py;
- `Camera` (camera.py): grid, initial camera, base_R_camera for camera-frame sensors;
- `Panels` (panels.py, device_panel.py): the GUI, refreshed by the GUI thread;
- `Publisher` (publisher.py): the display-rate pose thread (fast setters in fastpose.py);
- `FileWatcher` (reload.py): live reload of the shown file; placement.py places its robots.

Scene tree (documented in docs/scene.md; the e2e client relies on it):

    /grid
    /robots/<robot>                 frame: the robot's placement in the world (offset along y)
    /robots/<robot>/base, /links/<id>, ...   its RobotView
    /robots/<robot>/gizmos/<id>     its constraints' transform controls
"""

from __future__ import annotations

import logging
import threading
import time
from typing import Iterator

import viser

from .camera import Camera
from .constraints import Constraint
from .live import LiveRobot
from .panels import GUI_RATE_HZ, Panels
from .placement import place
from .publisher import Publisher
from .reload import FileWatcher, Source
from .robot_view import safe_name

__all__ = ["App", "Source", "LiveRobot", "Constraint", "safe_name"]

log = logging.getLogger(__name__)


class App:
    """Everything on one viser server: sources, live robots, GUI, publisher, file watcher."""

    def __init__(self, server: viser.ViserServer, sources: list[Source], rate: float = 500.0,
                 watch: bool = True):
        if not sources:
            raise ValueError("no robot to show")
        self.server = server
        self.sources = sources
        self.rate = rate
        self.watch = watch
        self.robots: list[LiveRobot] = []
        self.current: Source | None = None
        self.changed = threading.Event()  # something must be published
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
        for src in sources:
            src.stamp()
        self.camera = Camera(server, self._all_sensors)
        self.camera.setup()
        self.panels = Panels(self)
        self.panels.build()
        self.publisher = Publisher(server, self.changed, self.stop_event, self.build_lock,
                                   lambda: [r.publish for r in self.robots])
        from .obstacle_panel import CollisionPanel
        from .singularity_view import SingularityAheadPanel
        self.panels.collision = self.panels.add(CollisionPanel(self))
        self.panels.singularity_ahead = self.panels.add(SingularityAheadPanel(self))
        self.select(sources[0])
        self._start_threads()

    # -- hooks ------------------------------------------------------------------------------
    def allow(self, client_id: int | None, action: str, node: int | None = None) -> bool:
        """Whether client `client_id` may do `action` ("gizmo", "click", "joint", "constraint",
        "device", "select", "reset", "free") on `node`; every client can, until operator roles
        say otherwise (override or replace this method)."""
        return True

    def _all_sensors(self) -> Iterator:
        for r in list(self.robots):
            yield from r.sensors.values()

    def _wire(self, r: LiveRobot) -> None:
        """Connect a new robot's constraint events to the GUI and the hooks."""
        cs = r.constraints
        cs.allow = lambda client_id, action, node: self.allow(client_id, action, node)
        cs.on_change = lambda: self.panels.constraints.rebuild_robot(r)
        cs.on_choice = self.panels.constraints.show_choice

        def rejected() -> None:
            self.rejected += 1
        cs.on_reject = rejected

    # -- robots -----------------------------------------------------------------------------
    def select(self, src: Source) -> None:
        """Show the robots of `src` (parse it if needed); on error keep what is shown."""
        with self.build_lock:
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
        self.notes = []
        several = len(placements) > 1
        new = []
        with self.server.atomic():
            for p in placements:
                prefix = f"{safe_name(p.robot.name)} " if several else ""
                r = LiveRobot(self.server, doc, p.robot, p.offset, prefix, p.extent, self.rate,
                              self.changed, self.notes)
                self._wire(r)
                r.build()
                r.view.apply_visibility(self.show_frames, self.show_meshes, self.show_geom)
                new.append(r)
        self.robots = new
        self.camera.resend()  # the new serial sensors get the latest camera
        self.camera.frame(new)
        self.panels.rebuild()
        for r in new:
            # warm up (compiles the solver kernels on first use) before the thread starts
            r.engine.warmup()  # left out of the engine statistics
            r.singularity()
            r.start()
        self.server.flush()
        if self.notes:
            self.show_error("\n".join(f"- {n}" for n in self.notes[:10]), title="Warnings")

    def robot(self, robot_name: str) -> LiveRobot:
        for r in self.robots:
            if r.name == robot_name or r.robot.name == robot_name:
                return r
        raise KeyError(robot_name)

    def show_error(self, text: str | None, title: str = "Error") -> None:
        if text:
            self.reload_error = text if title == "Error" else self.reload_error
        else:
            self.reload_error = None
        self.panels.controls.show_error(text, title)

    def apply_visibility(self) -> None:
        for r in list(self.robots):
            r.view.apply_visibility(self.show_frames, self.show_meshes, self.show_geom)

    def reload(self, src: Source | None = None) -> bool:
        """Re-read a source; on error show it and keep the robot shown. True when rebuilt."""
        src = src or self.current
        if src is None or src.path is None:
            return False
        with self.build_lock:
            try:
                src.mtime = src.path.stat().st_mtime
                from .. import load_raff
                doc = load_raff(src.path)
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
        for t in self._threads:
            t.join(timeout=3.0)
        for r in self.robots:
            r.close()
