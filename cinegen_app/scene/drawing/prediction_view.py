"""The predicted robot: a translucent copy of a linked robot where the measured robot will be
once the commands already sent have arrived and been applied (`RobotLink.predicted`,
robot/prediction.py).

`Prediction(app, live_robot, link)` is a `Ghost` (ghost.py) under `/robots/<robot>/predicted`
(nodes `/robots/<robot>/predicted/links/<id>`), green, drawn while **Show prediction** (the
Robot link folder, robot_panel.py) is on; built when first shown. Under latency it leads the
measured ghost by the round trip; at rest the three robots coincide. The tool's predicted path
(the last link's origin from the measured state through the commands in flight, i.e. over the
next round trip) is a green line `/robots/<robot>/predicted/path`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import viser

from ...geometry import meshes
from .ghost import Ghost
from .robot_view import RobotView

if TYPE_CHECKING:
    from ...robot.link import RobotLink
    from .host import DrawingHost, DrawnRobot

PREDICTED_OPACITY = 0.3
PREDICTED_COLOR = (90, 200, 120)
#: points of the drawn tool path at most
PATH_POINTS = 60


class Prediction(Ghost):
    def __init__(self, app: DrawingHost, robot: DrawnRobot, link: RobotLink):
        super().__init__(app, robot, link)
        self.root = f"{robot.root}/predicted"
        self.view = RobotView(app.server, robot.robot, self.root, meshes.geometry_radius(robot.extent),
                              opacity=PREDICTED_OPACITY, on_click=None, notes=[])
        self.shown = True
        self._visible = False
        self.tool = max(robot.kin.nodes)  # the last link: the tool's path is drawn
        self._path: np.ndarray | None = None  # (k, 3) base frame, to draw
        self._path_drawn: np.ndarray | None = None
        self._path_handle: viser.LineSegmentsHandle | None = None

    def build(self) -> None:
        super().build()
        self._color(PREDICTED_COLOR)

    def show(self, on: bool) -> None:
        self.shown = bool(on)
        self._shown = None  # publish again (and show or hide the root)
        self.app.changed.set()

    def poll_once(self) -> None:
        """The predicted joints; when they changed, their poses and a publish."""
        if not self.shown:
            return
        path = self.link.predicted_path()
        if path is None:
            return
        p = path[-1]
        step = max(1, len(path) // PATH_POINTS)
        pts = np.array([self.robot.kin.forward(self.full_q(q))[self.tool][:3, 3]
                        for q in path[::step] + [path[-1]]])
        with self._lock:
            self._path = pts
        with self._lock:
            moved = self._measured is None or not np.array_equal(p, self._measured)
        if moved:
            poses = self.robot.kin.forward(self.full_q(p))
            with self._lock:
                self._measured, self._poses = p, poses
            self.app.changed.set()

    def publish(self) -> int:
        if not self.shown:
            if self._visible:
                self.view.root_handle.visible = self._visible = False
                return 1
            return 0
        n = self._publish_path()
        with self._lock:
            m, poses = self._measured, self._poses
        if m is None or poses is None or m is self._shown:
            return n
        n += self.view.publish(poses)
        if not self._visible:
            self.view.root_handle.visible = self._visible = True
            n += 1
        self._shown = m
        return n

    def _publish_path(self) -> int:
        """The tool's path as line segments (re-sent when it changed)."""
        with self._lock:
            pts = self._path
        if pts is None or pts is self._path_drawn:
            return 0
        self._path_drawn = pts
        if len(pts) < 2:
            pts = np.vstack([pts, pts])
        segs = np.stack([pts[:-1], pts[1:]], axis=1).astype(np.float32)
        h = self._path_handle
        if h is not None:
            try:
                h.points = segs
                return 1
            except Exception:
                pass
        self._path_handle = self.app.server.scene.add_line_segments(
            f"{self.root}/path", segs, colors=PREDICTED_COLOR, thickness=3.0, thickness_units="screen")
        return 1
