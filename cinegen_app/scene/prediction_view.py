"""The predicted robot: a translucent copy of a linked robot where the measured robot will be
once the commands already sent have arrived and been applied (`RobotLink.predicted`,
robot/prediction.py).

`Prediction(app, live_robot, link)` is a `Ghost` (ghost.py) under `/robots/<robot>/predicted`
(nodes `/robots/<robot>/predicted/links/<id>`), green, drawn while **Show prediction** (the
Robot link folder, robot_panel.py) is on; built when first shown. Under latency it leads the
measured ghost by the round trip; at rest the three robots coincide.
"""

from __future__ import annotations

import numpy as np

from . import meshes as M
from .ghost import Ghost
from .robot_view import RobotView

PREDICTED_OPACITY = 0.3
PREDICTED_COLOR = (90, 200, 120)


class Prediction(Ghost):
    def __init__(self, app, robot, link):
        super().__init__(app, robot, link)
        self.root = f"{robot.root}/predicted"
        self.view = RobotView(app.server, robot.robot, self.root, M.geometry_radius(robot.extent),
                              opacity=PREDICTED_OPACITY, on_click=None, notes=[])
        self.shown = True
        self._visible = False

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
        p = self.link.predicted()
        if p is None:
            return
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
        with self._lock:
            m, poses = self._measured, self._poses
        if m is None or poses is None or m is self._shown:
            return 0
        n = self.view.publish(poses)
        if not self._visible:
            self.view.root_handle.visible = self._visible = True
            n += 1
        self._shown = m
        return n
