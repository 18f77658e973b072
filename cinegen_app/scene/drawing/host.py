"""What the drawing parts use of the app and of a live robot, as two protocols.

The ghost, the prediction, the colour-by maps and the collision view are given the app and a
live robot; they name them by these protocols instead of `scene.app.App` and
`scene.live.LiveRobot`, which import the drawing package (a cycle otherwise). `App` and
`LiveRobot` have every member listed here (tests/app/test_scene_seams.py).

    DrawingHost   server, publisher, changed, show_meshes, show_geom
    DrawnRobot    name, root, server, robot, extent, kin, engine, view
"""

from __future__ import annotations

import threading
from typing import TYPE_CHECKING, Protocol

if TYPE_CHECKING:
    import viser

    from ...engine import Engine
    from ...kinematics import Kinematics
    from ...model import Robot
    from .publisher import Publisher
    from .robot_view import RobotView


class DrawingHost(Protocol):
    """The app as a drawing part sees it."""

    server: viser.ViserServer
    publisher: Publisher  # sources added and removed (a ghost, a collision view)
    changed: threading.Event  # set: something must be published
    show_meshes: bool  # the Display checkboxes
    show_geom: bool


class DrawnRobot(Protocol):
    """A live robot as a drawing part sees it."""

    name: str  # scene-safe name
    root: str  # its scene node, /robots/<name>
    server: viser.ViserServer
    robot: Robot  # the model
    extent: float  # m, its size (geometry radius, gizmo scale)
    kin: Kinematics
    engine: Engine
    view: RobotView
