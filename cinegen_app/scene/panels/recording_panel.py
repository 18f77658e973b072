"""The app's recording: the "Recording" panel and the hooks feeding the `SessionRecorder`.

    Recording     [x] Record · status line (file, seconds, messages, dropped, error) · directory

`attach_robot(rec, live)` connects a live robot's sources of samples to the recorder: the
engine's step listener (commanded joints, solver, targets), the gizmo poses and
serial-device readings (sensor channels) and the constraint events. Every
hook checks `rec.recording` first, so it costs one attribute read when not recording. The
robots shown are registered (`register_robot`: their file read for the attachments) when a
recording starts, and again after a reload during one.
"""

from __future__ import annotations

import logging
import threading
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable

import numpy as np

from ...record.recorder import RecordError
from ...record.session import SessionRecorder
from .base import Panel

if TYPE_CHECKING:
    from ..live import LiveRobot
    from .host import PanelHost

log = logging.getLogger(__name__)

#: The checkbox label (a contract: the client and the docs use it).
RECORD_LABEL = "Record"


def step_listener(rec: SessionRecorder, robot: str) -> Callable:
    """The engine's `on_step` for one robot: commanded joints, solver status, targets."""

    def on_step(q: np.ndarray, result: Any, atts) -> None:
        if not rec.recording:
            return
        targets = {n: (a.target if a.rotation else a.target[:3, 3], getattr(a.sensor, "device", "?"),
                       a.translation, a.rotation) for n, a in atts.items()}
        rec.on_step(robot, q, result, targets)

    return on_step


def robot_text_source(doc) -> dict:
    """`add_robot` arguments for the document's robot: its file when it is one on disk, else
    its RAFF text (`write_raff`)."""
    path = Path(str(getattr(doc, "source", "") or ""))
    if path.suffix and path.is_file():
        return {"path": path}
    from ...raff.writer import write_raff
    return {"text": write_raff(doc), "filename": f"{getattr(doc, 'name', 'robot') or 'robot'}.raff"}


def register_robot(rec: SessionRecorder, live: "LiveRobot") -> None:
    """`rec.add_robot` for a live robot: its text (and graphics files) from its document's file."""
    name, doc = live.robot.name, live.doc
    try:
        rec.add_robot(name, live.robot, **robot_text_source(doc))
    except Exception as exc:  # e.g. the file changed on disk since: keep its parsed form
        log.warning("recording: %s from its file: %s; keeping its RAFF text", name, exc)
        from ...raff.writer import write_raff
        rec.add_robot(name, live.robot, text=write_raff(doc), filename=f"{name}.raff")


def attach_robot(rec: SessionRecorder, live: "LiveRobot") -> None:
    """Connect a new live robot's hooks (engine, gizmos, devices) to the recorder; it is
    registered (its file read) at the start of a recording, or now when one is running."""
    live.recorder = rec
    live.engine.on_step = step_listener(rec, live.robot.name)
    if rec.recording:
        register_robot(rec, live)


class RecordingPanel(Panel):
    """"Recording": the Record checkbox and the recorder's status line."""

    def __init__(self, app: PanelHost, rec: SessionRecorder):
        super().__init__(app)
        self.rec = rec
        self._lock = threading.Lock()  # one start / stop at a time
        self._shown = ""
        self._errors: dict[str, int] = {}  # engine error counts seen, by robot
        # the recorder's state the checkbox last followed: a refresh moves the box only when the
        # recorder changed by itself (an error, a start or stop elsewhere), never over a click
        # whose callback has not run yet (viser sets the box first, runs the callback later)
        self._seen = rec.recording

    def build(self) -> None:
        g = self.gui
        with g.add_folder("Recording"):
            self.box = g.add_checkbox(RECORD_LABEL, initial_value=self.rec.recording,
                                      hint="record the session (MCAP) into the recording directory")
            self.md = g.add_markdown(self.rec.status_text())
            self.where = g.add_markdown(f"directory `{self.rec.directory}` · format {self.rec.fmt}")

        @self.box.on_update
        def _(event) -> None:  # a plain function: viser runs it in its thread pool
            if event.client_id is None:
                return  # our own update (see set_box)
            if not self.app.allow(event.client_id, "record"):
                self.set_box(self.rec.recording)
                return
            self.toggle(bool(event.target.value))

        reset = getattr(getattr(self.app.panels, "controls", None), "reset", None)
        if reset is not None:  # "Reset to home" is an event of the recording
            @reset.on_click
            def _(event) -> None:
                if self.app.allow(event.client_id, "reset"):
                    self.rec.event("reset", robot=None, by=event.client_id)

    def start(self) -> Path:
        """Start a recording (RecordError when it cannot); the checkbox shows it."""
        with self._lock:
            self.rec.clear_robots()
            for r in list(self.app.robots):
                register_robot(self.rec, r)
            path = self.rec.start()
            self._seen = True
            self._errors = {r.robot.name: r.engine.stats.errors for r in list(self.app.robots)}
            self._engine_stats()
            log.info("recording to %s", path)
            self.set_box(True)
            self.show(self.rec.status_text())
            return path

    def stop(self) -> Path | None:
        """Finish the recording (if one runs); return the last file written (None: none yet)."""
        with self._lock:
            was = self.rec.recording
            self._engine_stats()
            path = self.rec.stop()
            self._seen = False
            if was:
                log.info("recorded %s", path)
            self.set_box(False)
            self.show(self.rec.status_text())
            return path

    def toggle(self, on: bool) -> None:
        """Start or stop a recording (the checkbox's action); a start that fails is shown."""
        if on and not self.rec.recording:
            try:
                self.start()
            except RecordError as exc:
                self.set_box(False)
                self.show(f"**Cannot record**: {exc}")
        elif not on:
            self.stop()

    def set_box(self, value: bool) -> None:
        if bool(self.box.value) != value:
            self.box.value = value

    def show(self, text: str) -> None:
        if text != self._shown:
            self._shown = text
            self.md.content = text

    def on_error(self, message: str) -> None:
        """A write error (the writer thread): untick, show it; teleoperation goes on."""
        self.set_box(False)
        self.show(f"**Recording error**: {message}")

    def refresh(self, now: float) -> None:
        st = self.rec.recorder.status()
        if st["state"] == "error":
            return  # on_error's text stays until the next start
        if self.rec.recording:
            self._engine_errors()
        if self._lock.acquire(blocking=False):  # not in the middle of a start / stop
            try:
                on = self.rec.recording
                if on != self._seen:  # the recorder changed by itself: the box follows
                    self._seen = on
                    self.set_box(on)
                if not self._shown.startswith("**Cannot record**") or self.rec.recording:
                    self.show(self.rec.status_text())
            finally:
                self._lock.release()

    def _engine_stats(self) -> None:
        """An `engine.stats` event per robot (at start and stop): the engine's own counters, so
        a reader can check that every solver step is in the file."""
        for r in list(self.app.robots):
            st = r.engine.stats
            self.rec.event("engine_stats", robot=r.robot.name, ticks=st.ticks, steps=st.steps,
                           rate_hz=round(st.rate_hz, 1), target_rate_hz=st.target_rate_hz)

    def _engine_errors(self) -> None:
        """New engine errors since the last look become `error` events."""
        for r in list(self.app.robots):
            st = r.engine.stats
            seen = self._errors.get(r.robot.name)
            if seen is not None and st.errors > seen:
                self.rec.event("error", robot=r.robot.name, message=str(st.last_error)[:500],
                               count=st.errors - seen)
            self._errors[r.robot.name] = st.errors

