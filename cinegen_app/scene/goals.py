"""What a gizmo asks of its link: a position goal or a full-pose goal.

A gizmo added by clicking a link is a position goal (`CLICK_DOF`: 3 translations, no rotation,
its rotation rings hidden): an intermediate link held by its position leaves the arm's
self-motion free, so the elbow swings when dragged while the hand holds (a full-pose target on
an elbow locks that self-motion). Its "full pose <node>" checkbox (`FULL_POSE_LABEL`) makes it a
full-pose goal and back (`set_full_pose`). Gizmos of declared sensor constraints keep the dof
their sensor declares (`translation` / `rotation` of the RAFF `sensor` block).
"""

from __future__ import annotations

import logging

from ..rotations import matrix_to_quat_wxyz

log = logging.getLogger(__name__)

#: (translation, rotation) dof of a gizmo added by clicking a link.
CLICK_DOF = (3, 0)
#: Label of a clicked gizmo's checkbox (the robot prefix goes in front for several robots).
FULL_POSE_LABEL = "full pose {node}"


def set_full_pose(robot, node: int, full: bool) -> bool:
    """Make the clicked gizmo of `node` on live robot `robot` (its `.constraints`, a
    ConstraintSet with its `.lock`, and `.engine`) a full-pose goal (`full`) or a position goal.

    The target restarts at the link's current pose (no jump), the rotation rings show or
    hide, the engine is woken. Returns False (nothing changed) for an unknown node or a
    declared constraint (its sensor's dof stay)."""
    cs, engine = robot.constraints, robot.engine
    with cs.lock:
        c = cs.get(node)
        if c is None or not c.runtime:
            return False
        rotation = 3 if full else 0
        if c.rotation == rotation:
            return True
        c.rotation = rotation
        c.gizmo_sensor.rotation = rotation
        pose = engine.poses()[node]
        if c.handle is not None:
            c.handle.disable_rotations = not full
            c.handle.position = tuple(float(x) for x in pose[:3, 3])
            c.handle.wxyz = tuple(float(x) for x in matrix_to_quat_wxyz(pose[:3, :3]))
            cs.gizmo_poses.remember(cs.gizmo_name(node), pose)
        c.last_pose = pose.copy()
        if c.choice == "gizmo":
            engine.attach(node, c.gizmo_sensor, c.translation, c.rotation)
    engine.wake()
    return True
