"""`cinegen replay FILE.mcap [--port 8080]`: a recorded session in the browser with a timeline.

The robots are rebuilt from the texts and graphics files attached to the recording (not from
what is on disk now; `package://` meshes of other packages through `--package-path`). The commanded robot is drawn solid, the measured one (when recorded)
as a translucent ghost, the targets as small spheres; the GUI has Play / Pause, a speed
slider (0.1x to 10x), a time slider to scrub and the events up to the current time.
With `--driver sim|zenoh` the replayed commanded joints also go to a robot through the robot
link (`robots.py`: Enable motion, Stop, the measured robot as a ghost).

The robots are drawn as the live app draws them (`drawings.py`: the live `RobotView`, placement
and camera framing), so a replayed robot looks exactly like the live one.
"""

from __future__ import annotations

import logging
import threading
import time

import numpy as np

from .drawings import RobotDrawing, build_scene, sample_index, show_at

__all__ = ["Replay", "RobotDrawing", "build_scene", "sample_index", "show_at", "SPEED_MIN", "SPEED_MAX"]

log = logging.getLogger(__name__)

SPEED_MIN, SPEED_MAX = 0.1, 10.0
PLAYBACK_RATE_HZ = 30.0


class Replay:
    """The timeline GUI and its playback thread."""

    def __init__(self, server, rec, args=None):
        self.server, self.rec = server, rec
        self.drawings, _ = build_scene(server, rec)
        self.robots: list = []  # ReplayRobot per recorded robot with --driver
        self.panel = None
        self.t0, self.t1 = rec.start, max(rec.end, rec.start + 1e-3)
        self.now = self.t0
        self.playing = False
        self.speed = 1.0
        self.target_handles: dict = {}
        self._stop = threading.Event()
        g = server.gui
        self.play = g.add_button("Play")
        self.pause = g.add_button("Pause")
        self.speed_slider = g.add_slider("Speed (x)", min=SPEED_MIN, max=SPEED_MAX, step=0.1, initial_value=1.0)
        self.time_slider = g.add_slider("Time (s)", min=0.0, max=round(self.t1 - self.t0, 3), step=0.001,
                                        initial_value=0.0)
        self.events_md = g.add_markdown("")
        self.telemetry_md = g.add_markdown("")  # the recorded telemetry at the replay time (replay_telemetry.py)
        self._setting = False
        if args is not None and getattr(args, "driver", None):
            self._robot_links(args)

        @self.play.on_click
        def _(_e) -> None:
            if self.now >= self.t1:
                self.now = self.t0
            self.playing = True

        @self.pause.on_click
        def _(_e) -> None:
            self.playing = False

        @self.speed_slider.on_update
        def _(_e) -> None:
            self.speed = float(np.clip(self.speed_slider.value, SPEED_MIN, SPEED_MAX))

        @self.time_slider.on_update
        def _(_e) -> None:
            if not self._setting:  # the operator scrubbed
                self.seek(float(self.time_slider.value))

        self.show()
        self.thread = threading.Thread(target=self._loop, name="cinegen-replay", daemon=True)
        self.thread.start()

    def _robot_links(self, args) -> None:
        """A robot link per recorded robot and the Robot panel (raises ReplayError on a joint mismatch)."""
        from .robots import ReplayRobot, ReplayRobotPanel

        def on_event(robot, kind, detail):
            if self.panel is not None:
                self.panel.on_event(robot, kind, detail)

        for name, cmd, _ghost in self.drawings:
            self.robots.append(ReplayRobot(self.server, name, cmd, self.rec.series(name, "commanded"), args,
                                           on_event=on_event))
        self.panel = ReplayRobotPanel(self.server, self.robots, on_stop=self.pause_playback)

    def start_robots(self) -> None:
        """Start the drivers and command threads (ZenohLinkError when a session cannot open)."""
        for r in self.robots:
            r.start()

    def pause_playback(self) -> None:
        self.playing = False

    def seek(self, time_s: float) -> None:
        """Jump the timeline to `time_s` s from the start (what the Time slider does)."""
        self.now = float(np.clip(self.t0 + time_s, self.t0, self.t1))
        self.show()

    def show(self) -> None:
        with self.server.atomic():  # one display frame: every node of it applied at once
            show_at(self.rec, self.drawings, self.now, self.target_handles)
        for r in self.robots:
            r.follow(self.now)
        from .telemetry import telemetry_markdown
        text = telemetry_markdown(self.rec, [name for name, _, _ in self.drawings], self.now)
        if text != self.telemetry_md.content:
            self.telemetry_md.content = text
        ev = [m for t, m in self.rec.events if t <= self.now][-8:]
        self.events_md.content = "**Events**\n\n" + ("\n".join(
            f"- {e['header']['stamp']['sec'] + e['header']['stamp']['nsec'] * 1e-9 - self.t0:.2f} s "
            f"{e.get('kind')}" for e in ev) or "none yet")

    def _loop(self) -> None:
        period = 1.0 / PLAYBACK_RATE_HZ
        last = time.monotonic()
        while not self._stop.wait(period):
            now = time.monotonic()
            dt, last = now - last, now
            if self.panel is not None:
                try:
                    self.panel.refresh()
                except Exception:
                    log.exception("replay robot panel")
            if not self.playing:
                continue
            try:
                self.now = min(self.t1, self.now + dt * self.speed)
                if self.now >= self.t1:
                    self.playing = False
                self._setting = True
                try:
                    self.time_slider.value = round(self.now - self.t0, 3)
                finally:
                    self._setting = False
                self.show()
            except Exception:
                log.exception("replay step")

    def close(self) -> None:
        """End playback; robot links Stop (decelerate to standstill within the limits), then close."""
        self.playing = False
        for r in self.robots:
            try:
                r.stop_and_close()
            except Exception:
                log.exception("closing the robot link of %s", r.name)
        self._stop.set()
        self.thread.join(2.0)
