"""Binds a live robot to its robot link: engine q → command target, measured q → engine on (re)connect, events.

`Teleop(app, live_robot, link)` (`app` a `TeleopHost`) is made by `App` for each shown robot that has a link
(`cinegen serve FILE --driver sim|zenoh`; see docs/robot-link.md):

- every new q of the engine becomes the link's target (`RobotLink.set_target`; for a
  parallel robot its actuated joints, `q[limits.index]`); an operator who stops moving
  leaves q, hence the target, where it is: the robot holds;
- on connect and when a lost link comes back, the engine restarts from the measured joints
  (`Engine.resync`), so the commanded robot starts where the real one is and never jumps;
- every link event is kept for the Robot panel, turns "Enable motion" off when motion was
  disabled, stopped or the link was lost, and goes to `App.on_robot_event` (the recording).

The link itself (thread, driver) belongs to `cinegen serve`, which starts it before the app
and stops it on Ctrl-C; a reload of the file stops a moving robot and re-binds the same link
to the new live robot, which starts again from the measured joints.
"""

from __future__ import annotations

import logging
import threading
from typing import TYPE_CHECKING, Callable, Protocol

import numpy as np

if TYPE_CHECKING:
    from ..record.session import SessionRecorder
    from ..robot.link import RobotLink
    from .live import LiveRobot

log = logging.getLogger(__name__)

#: Events after which the "Enable motion" checkbox shows off.
MOTION_OFF = ("disabled", "stopped", "link lost")


class TeleopHost(Protocol):
    """The app as a `Teleop` sees it (`App` has these; scene.app imports this module)."""

    changed: threading.Event  # set: something must be published
    recording: SessionRecorder  # the measured states go to it while it records

    def on_robot_event(self, robot: str, kind: str, detail: str) -> None: ...


class Teleop:
    """One live robot bound to one `RobotLink` (see the module docstring)."""

    def __init__(self, app: TeleopHost, robot: LiveRobot, link: RobotLink):
        self.app = app
        self.robot = robot
        self.link = link
        self.index = link.limits.index  # columns of q the link commands (None: all)
        self.on_motion_off: Callable[[str], None] | None = None  # the Robot panel's checkbox
        self._bound = False

    # -- binding ----------------------------------------------------------------------------
    def bind(self) -> None:
        """Take over the link's callbacks, feed it the engine's q, start from the measured q."""
        link = self.link
        link.on_event = self._on_event
        link.on_connect = self._on_connect
        link.on_measured = self._on_measured
        self.robot.engine.add_q_sink(self._on_q)
        self._bound = True
        q = link.initial_q() if link.link == "ok" else None
        if q is not None:  # connected before the app was built: start there now
            self._on_connect(q)
        else:
            self._on_q(self.robot.engine.q)

    def unbind(self) -> None:
        """The live robot goes away (reload, another file shown): the Stop behaviour when motion
        was enabled, and the engine no longer feeds the link (it holds its last target)."""
        if self._bound:
            self.on_motion_off = None  # the panel row goes away with the robot
            if self.link.enabled:
                self.link.stop()
            self.robot.engine.remove_q_sink(self._on_q)
            self.link.on_measured = None
            self._bound = False

    # -- callbacks --------------------------------------------------------------------------
    def _on_measured(self, state) -> None:
        """Link thread: each new measured state goes to the recording (`/<robot>/joints/measured`)."""
        rec = getattr(self.app, "recording", None)
        if rec is not None and rec.recording:
            from ..record.channels import telemetry_of
            lat = self.link.driver.round_trip.stats()
            rec.on_measured(self.robot.robot.name, list(state.name), state.position, state.velocity,
                            stamp=state.stamp, telemetry=telemetry_of(state, None if lat is None else lat["median"]))
    def _on_q(self, q: np.ndarray) -> None:
        """Engine thread (engine lock held): the commanded robot moved."""
        target = q if self.index is None else q[self.index]
        try:
            self.link.set_target(target)
        except ValueError as exc:  # not finite / wrong size: keep the last target
            log.warning("robot %s: target not sent: %s", self.robot.name, exc)

    def _on_connect(self, measured: np.ndarray) -> None:
        """Link thread: the first measured state; the commanded robot starts there."""
        self.resync(measured)

    def resync(self, measured: np.ndarray) -> None:
        """Put the engine's q at the measured joints (the rest of q kept for a parallel robot)."""
        engine = self.robot.engine
        if self.index is None:
            q = np.asarray(measured, dtype=float)
        else:
            q = engine.q
            q[self.index] = measured
        try:
            engine.resync(q)
        except ValueError as exc:
            log.warning("robot %s: cannot start from the measured joints: %s", self.robot.name, exc)
        self.app.changed.set()

    def _on_event(self, kind: str, detail: str) -> None:
        """Link thread: log is done by the link; here the GUI, the resync and the recording."""
        if kind == "link back":
            st = self.link.status()
            if st.measured is not None:
                self.resync(st.measured)
        if kind in MOTION_OFF and self.on_motion_off is not None:
            try:
                self.on_motion_off(kind)
            except Exception:
                log.exception("robot panel: motion off")
        hook = getattr(self.app, "on_robot_event", None)
        if hook is not None:
            try:
                hook(self.robot.robot.name, kind, detail)
            except Exception:
                log.exception("robot event hook")
