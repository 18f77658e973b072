"""The measured robot ("ghost"): a translucent copy of a robot drawn at the joints its robot link measures.

`Ghost(app, live_robot, link)` (a `DrawingHost` and a `DrawnRobot`, host.py) draws a second
`RobotView` under `/robots/<robot>/measured` (nodes `/robots/<robot>/measured/links/<id>`, no
click callback), placed with the robot.
A `cinegen-ghost` thread polls `link.status().measured` at 30 Hz: when it changed, it computes
the forward kinematics and wakes the publisher (`publish()`, a publisher source inside
`server.atomic()`, moves the ghost); at every poll it measures the **gap**: the largest
distance between a commanded link origin and the same measured one. Above
`GAP_WARN` (5 mm) the ghost turns amber, below `GAP_OK` it is blue-grey again; the Robot
panel shows the gap and its link.

A parallel robot's link measures its actuated joints only: the ghost then takes its passive
joints from the commanded robot (an approximation while the two differ).
"""

from __future__ import annotations

import logging
import threading
from typing import TYPE_CHECKING

import numpy as np

from ...geometry import meshes
from .robot_view import RobotView

if TYPE_CHECKING:
    from ...robot.link import RobotLink
    from .host import DrawingHost, DrawnRobot

log = logging.getLogger(__name__)

#: Opacity of the measured robot.
GHOST_OPACITY = 0.4
#: Its colour while it follows the commanded robot, and when it lags behind.
GHOST_COLOR = (120, 160, 220)
GAP_COLOR = (255, 170, 0)
#: The gap (m) above which the ghost turns amber, and below which it is blue-grey again.
GAP_WARN = 0.005
GAP_OK = 0.003
#: Polls of the measured state a second.
POLL_HZ = 30.0


class Ghost:
    """The measured copy of one live robot (see the module docstring)."""

    def __init__(self, app: DrawingHost, robot: DrawnRobot, link: RobotLink):
        self.app = app
        self.robot = robot
        self.link = link
        self.index = link.limits.index
        self.root = f"{robot.root}/measured"
        self.view = RobotView(app.server, robot.robot, self.root, meshes.geometry_radius(robot.extent),
                              opacity=GHOST_OPACITY, on_click=None, notes=[])
        self.gap = 0.0  # m, now
        self.gap_node: int | None = None
        self.lagging = False  # amber
        self._lock = threading.Lock()
        self._measured: np.ndarray | None = None  # latest measured joints (link order)
        self._poses: dict | None = None  # their link poses (base frame)
        self._shown: np.ndarray | None = None  # the joints the ghost was last drawn at
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    # -- lifecycle --------------------------------------------------------------------------
    def build(self) -> None:
        """Draw the ghost at the commanded pose (moved once a measured state arrives); start polling."""
        self.view.build(self.robot.engine.poses())
        self.view.apply_visibility(False, self.app.show_meshes, self.app.show_geom)
        self._color(GHOST_COLOR)
        self.view.root_handle.visible = False  # shown with the first measured state
        self.app.publisher.add_source(self.publish)
        self._thread = threading.Thread(target=self._poll, name="cinegen-ghost", daemon=True)
        self._thread.start()

    def close(self) -> None:
        """Stop polling and publishing (the nodes go with the live robot's `remove_nodes`)."""
        self._stop.set()
        self.app.publisher.remove_source(self.publish)
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=1.0)
        self._thread = None

    def apply_visibility(self, show_meshes: bool, show_geom: bool) -> None:
        self.view.apply_visibility(False, show_meshes, show_geom)

    # -- the poll thread --------------------------------------------------------------------
    def _poll(self) -> None:
        while not self._stop.wait(1.0 / POLL_HZ):
            try:
                self.poll_once()
            except Exception:
                log.exception("ghost")

    def poll_once(self) -> None:
        """Read the measured joints; when they changed, their poses and a publish; the gap."""
        m = self.link.status().measured
        if m is None:
            return
        with self._lock:
            moved = self._measured is None or not np.array_equal(m, self._measured)
        if moved:
            poses = self.robot.kin.forward(self.full_q(m))
            with self._lock:
                self._measured, self._poses = m, poses
            self.app.changed.set()
        with self._lock:
            poses = self._poses
        if poses is not None:
            self._measure_gap(self.robot.engine.poses(), poses)

    def full_q(self, measured: np.ndarray) -> np.ndarray:
        """The robot's whole q at the measured joints."""
        if self.index is None:
            return np.asarray(measured, dtype=float)
        q = self.robot.engine.q
        q[self.index] = measured
        return q

    # -- per frame (publisher thread, inside server.atomic()) -------------------------------
    def publish(self) -> int:
        """Move the ghost to the latest measured joints; returns how many nodes were set."""
        with self._lock:
            m, poses = self._measured, self._poses
        if m is None or poses is None or m is self._shown:
            return 0
        n = self.view.publish(poses)
        if self._shown is None:
            self.view.root_handle.visible = True
            n += 1
        self._shown = m
        return n

    def _measure_gap(self, commanded: dict, measured: dict) -> None:
        worst, node = 0.0, None
        for nid, T in measured.items():
            C = commanded.get(nid)
            if C is None:
                continue
            d = float(np.linalg.norm(C[:3, 3] - T[:3, 3]))
            if d > worst:
                worst, node = d, nid
        self.gap, self.gap_node = worst, node
        if not self.lagging and worst > GAP_WARN:
            self._color(GAP_COLOR)
            self.lagging = True  # after the colour: whoever reads it sees the ghost amber
        elif self.lagging and worst < GAP_OK:
            self._color(GHOST_COLOR)
            self.lagging = False

    def _color(self, color) -> None:
        """Every drawn part of the ghost in one colour."""
        v = self.view
        handles = [h for _, h, _, _ in (x for parts in v.file_meshes.values() for x in parts)]
        handles += [h for parts in v.geom_nodes.values() for h in parts]
        for h in handles:
            if hasattr(h, "color"):
                try:
                    h.color = color
                except Exception:
                    log.debug("ghost colour", exc_info=True)
