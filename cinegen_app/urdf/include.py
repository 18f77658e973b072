"""The RAFF `urdf "file"` include: a robot's tree (base, links, frames) taken from a URDF file.

The RAFF parser calls `merge_urdf_tree(robot, path, line)` for `robot X { urdf "tree.urdf" ... }`
and then resolves the names its constraints, sensors, colours and `actuated` use through the
returned tables (URDF link names → node ids, URDF joint names → link ids).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

from ..model import Robot
from ..errors import RaffError
from .converting import node_names, robot_from_urdf
from .reading import read_urdf

__all__ = ["merge_urdf_tree", "UrdfTree"]


@dataclass
class UrdfTree:
    """What an include brought: name tables and the URDF's warnings."""

    nodes: dict[str, int] = field(default_factory=dict)  # URDF link name -> node id (root: 0)
    joints: dict[str, int] = field(default_factory=dict)  # URDF joint name -> link id
    warnings: list[str] = field(default_factory=list)


def merge_urdf_tree(robot: Robot, path: str | os.PathLike, line: int = 0, *, source: str = "<string>",
                    base_dir: str | os.PathLike | None = None, text: str | None = None,
                    xacro_args: dict[str, str] | None = None) -> UrdfTree:
    """Fill `robot.base`, `robot.links`, `robot.frames` (and `robot.urdf`) from a URDF or xacro file.

    `path` is taken relative to `base_dir` (the RAFF file's folder) when relative. Problems with
    the URDF itself are RaffErrors located in the URDF file; a missing file, or a robot that
    already has links or frames, is a RaffError at `source:line` (the RAFF `urdf` statement).
    """
    p = Path(path).expanduser()
    if not p.is_absolute() and base_dir is not None:
        p = Path(base_dir) / p
    if robot.links or robot.frames:
        raise RaffError(f"robot {robot.name!r}: `urdf` takes the whole tree from {p.name}; the robot "
                        "cannot also define links or frames", source, line, 0, text)
    if not p.is_file():
        raise RaffError(f"robot {robot.name!r}: URDF file not found: {p}", source, line, 0, text)
    model = read_urdf(p, xacro_args)
    name = robot.name
    robot_from_urdf(model, robot)
    robot.name = name
    joints = {lk.name: nid for nid, lk in robot.links.items() if lk.name}
    return UrdfTree(nodes=node_names(robot), joints=joints, warnings=list(model.warnings))
