"""The browser gizmo as a sensor: its readings are absolute poses in the robot base frame.

The scene (the only viser user) pushes the pose of a transform control into a
`GizmoSensor` on every drag update; the engine reads it like any other sensor. Poses from
a client are untrusted: non-finite numbers, positions farther than `MAX_POSITION_M` and
zero or non-finite quaternions are rejected without touching the state, and counted.
"""

from __future__ import annotations

import threading
import time

import numpy as np

from ..rotations import matrix_to_quat_wxyz, quat_wxyz_to_matrix
from .base import Reading, Sensor

__all__ = ["GizmoSensor", "validate_pose", "matrix_to_quat_wxyz", "quat_wxyz_to_matrix",
           "MAX_POSITION_M", "MIN_QUATERNION_NORM"]

#: Largest accepted |position| of a gizmo pose, m.
MAX_POSITION_M = 1e3
#: Smallest accepted quaternion norm (before normalisation).
MIN_QUATERNION_NORM = 1e-6


def validate_pose(position, wxyz) -> np.ndarray | None:
    """The 4x4 pose of a client's (position, wxyz), or None when it is not acceptable."""
    try:
        p = np.asarray(position, dtype=float).reshape(-1)
        q = np.asarray(wxyz, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        return None
    if p.shape != (3,) or q.shape != (4,):
        return None
    if not (np.all(np.isfinite(p)) and np.all(np.isfinite(q))):
        return None
    if float(np.linalg.norm(p)) > MAX_POSITION_M:
        return None
    n = float(np.linalg.norm(q))
    if not np.isfinite(n) or n < MIN_QUATERNION_NORM:
        return None
    T = np.eye(4)
    T[:3, :3] = quat_wxyz_to_matrix(q)  # finite, norm checked above: never raises
    T[:3, 3] = p
    return T


class GizmoSensor(Sensor):
    """A sensor fed by a browser transform control (absolute poses, base frame)."""

    device = "gizmo"
    wakes_engine = True  # the scene wakes the engine after every push (scene/constraints.py)

    def __init__(self, sensor_id: int = 0, translation: int = 3, rotation: int = 3, name: str | None = None):
        super().__init__(sensor_id, translation, rotation, name)
        self._count_lock = threading.Lock()
        self.accepted = 0
        self.rejected = 0
        self.dragging = False

    def push_pose(self, position, wxyz, timestamp: float | None = None) -> bool:
        """Validate a (position m, wxyz) pose and push it; False (and counted) when rejected."""
        T = validate_pose(position, wxyz)
        with self._count_lock:
            if T is None:
                self.rejected += 1
                return False
            self.accepted += 1
        self.push(Reading(pose=T, timestamp=time.monotonic() if timestamp is None else timestamp))
        return True

    def push_matrix(self, base_T_target: np.ndarray) -> bool:
        """Push a 4x4 pose (validated the same way)."""
        T = np.asarray(base_T_target, dtype=float)
        if T.shape != (4, 4) or not np.all(np.isfinite(T)):
            with self._count_lock:
                self.rejected += 1
            return False
        return self.push_pose(T[:3, 3], matrix_to_quat_wxyz(T[:3, :3]))

    def rezero(self) -> None:
        """Ask the engine to snap the target to where the node is."""
        self.push(Reading(events=("rezero",), timestamp=time.monotonic()))
