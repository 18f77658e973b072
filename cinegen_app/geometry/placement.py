"""Placing a file's robots side by side along y, by their extents at home, the row centred on the origin."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import meshes


@dataclass
class Placement:
    """Where one robot stands: its base at `offset` (world, m); `extent` sizes its geometry."""

    robot: object
    offset: np.ndarray
    extent: float


def place(robots: list) -> list[Placement]:
    """Placements of `robots` in a row along y with a gap of 0.2 extents. Assembles each
    robot's kinematics: raises (KinematicsError) when one cannot be assembled."""
    from ..kinematics import Kinematics

    out: list[Placement] = []
    y = 0.0
    first = True
    for robot in robots:
        kin = Kinematics(robot)
        poses = kin.forward(np.asarray(kin.home(), dtype=float))
        ext = meshes.robot_extent(robot, poses)
        pts = np.array([np.asarray(T)[:3, 3] for T in poses.values()] + [np.zeros(3)])
        r = meshes.geometry_radius(ext) * 4
        ylo, yhi = float(pts[:, 1].min()) - r, float(pts[:, 1].max()) + r
        off = 0.0 if first else y - ylo + 0.2 * ext
        first = False
        out.append(Placement(robot, np.array([0.0, off, 0.0]), ext))
        y = off + yhi
    if len(out) > 1:  # centre the row on the origin
        mid = (out[0].offset[1] + out[-1].offset[1]) / 2.0
        for p in out:
            p.offset = p.offset - np.array([0.0, mid, 0.0])
    return out
