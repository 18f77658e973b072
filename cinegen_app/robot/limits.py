"""Per-joint limit arrays of a robot (names, position, velocity, acceleration) with the documented defaults."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["JointLimits", "joint_limits", "DEFAULT_VELOCITY", "DEFAULT_ACCELERATION"]

#: Conservative defaults where a file gives no `velocity` / `acceleration` (SI):
#: revolute 30 deg/s and 90 deg/s^2, prismatic 0.1 m/s and 0.3 m/s^2.
DEFAULT_VELOCITY = {"revolute": math.radians(30.0), "prismatic": 0.1}
DEFAULT_ACCELERATION = {"revolute": math.radians(90.0), "prismatic": 0.3}


@dataclass
class JointLimits:
    """Everything the robot link needs about the joints, in q order (SI: rad, m)."""

    names: list[str]
    lower: np.ndarray
    upper: np.ndarray
    vmax: np.ndarray
    amax: np.ndarray
    revolute: np.ndarray  # bool per joint
    index: np.ndarray | None = None  # columns of the full q these joints are (None: all, in order)

    @property
    def n(self) -> int:
        return len(self.names)

    def to_gui(self, q) -> np.ndarray:
        """SI values to GUI units (deg, mm)."""
        q = np.asarray(q, dtype=float)
        return np.where(self.revolute, np.degrees(q), q * 1000.0)

    def from_gui(self, values) -> np.ndarray:
        """GUI units (deg, mm) to SI."""
        v = np.asarray(values, dtype=float)
        return np.where(self.revolute, np.radians(v), v / 1000.0)


def joint_limits(robot, kin, joints=None) -> JointLimits:
    """Limits of `kin.joints` (a `Kinematics` of `robot`), or of the subset `joints` (link ids,
    e.g. `kin.actuated` for a parallel robot): `Link.joint_name`, `kin.limits`,
    `Link.velocity` / `Link.acceleration` or the defaults above. `index` maps them into q."""
    ids = list(kin.joints) if joints is None else list(joints)
    cols = np.array([kin.joint_index[j] for j in ids], dtype=int)
    names, vmax, amax = [], [], []
    for j in ids:
        link = robot.links[j]
        names.append(link.joint_name)
        vmax.append(link.velocity if link.velocity else DEFAULT_VELOCITY[link.joint])
        amax.append(link.acceleration if link.acceleration else DEFAULT_ACCELERATION[link.joint])
    lim = np.asarray(kin.limits, dtype=float).reshape(-1, 2)[cols]
    return JointLimits(names, lim[:, 0].copy(), lim[:, 1].copy(), np.asarray(vmax, dtype=float),
                       np.asarray(amax, dtype=float), np.asarray(kin.revolute, dtype=bool)[cols].copy(),
                       None if joints is None else cols)
