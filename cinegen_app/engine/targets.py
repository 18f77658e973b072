"""Sensor readings to solver targets: pose increments (world, link, camera frame), readings, solver target forms, pins."""

from __future__ import annotations

import time
from typing import Callable, Iterable, Mapping

import numpy as np

from .types import Attachment
from ..rotations import rotvec_to_matrix
from ..sensors.base import Reading


def apply_delta(base_T_target: np.ndarray, delta: np.ndarray, frame: str,
                camera_R: np.ndarray | None = None) -> np.ndarray:
    """Move a target pose by a 6-vector increment (dx, dy, dz m; rotation vector rad).

    world:  translation and rotation axes in the robot base frame; the rotation turns the
            target about its own origin (p' = p + dp, R' = Exp(rw) R);
    link:   both in the target's own frame (p' = p + R dp, R' = R Exp(rl));
    camera: like world after mapping the increment by base_R_camera.
    """
    T = np.array(base_T_target, dtype=float)
    d = np.asarray(delta, dtype=float)
    dp, rv = d[:3], d[3:6]
    R, p = T[:3, :3], T[:3, 3]
    if frame == "camera":
        Rc = np.eye(3) if camera_R is None else np.asarray(camera_R, dtype=float)
        dp, rv = Rc @ dp, Rc @ rv
        frame = "world"
    out = np.eye(4)
    if frame == "world":
        out[:3, :3] = rotvec_to_matrix(rv) @ R
        out[:3, 3] = p + dp
    elif frame == "link":
        out[:3, :3] = R @ rotvec_to_matrix(rv)
        out[:3, 3] = p + R @ dp
    else:
        raise ValueError(f"unknown delta frame {frame!r}")
    return out


def apply_reading(att: Attachment, rd: Reading, pose_of: Callable[[int], np.ndarray],
                  now: float | None = None) -> bool:
    """Apply one sensor reading to its attachment's target: an absolute pose replaces it, an
    increment moves it (`apply_delta`), the event "rezero" snaps it to the node's pose
    (`pose_of(node)`, base_T_node, asked only when needed). A reading that moves the target
    stamps `moved_at` with `now` (the engine's clock; None: time.monotonic()): a drag, a rezero is
    not one. Returns whether the target was set; a pose or an increment makes the attachment
    active again, a rezero leaves it as it is."""
    changed = False
    before = att.target
    if rd.pose is not None:
        T = np.asarray(rd.pose, dtype=float)
        if T.shape == (4, 4) and np.all(np.isfinite(T)):
            if att.translation == 0:  # orientation only: keep the position target
                T = T.copy()
                T[:3, 3] = att.target[:3, 3]
            att.target = T.copy()
            changed = True
    if rd.delta is not None:
        d = np.asarray(rd.delta, dtype=float).reshape(-1)
        if d.shape == (6,) and np.all(np.isfinite(d)):
            if att.translation == 0:
                d = np.concatenate([np.zeros(3), d[3:]])
            if att.rotation == 0:
                d = np.concatenate([d[:3], np.zeros(3)])
            base = att.target
            if att.position_only:
                # the link frame of a position target is the node's actual orientation
                base = att.target.copy()
                base[:3, :3] = pose_of(att.node)[:3, :3]
            att.target = apply_delta(base, d, rd.frame, rd.camera_R)
            changed = True
    if changed and not np.array_equal(att.target, before):  # moved: a drag (a rezero is not)
        att.moved_at = time.monotonic() if now is None else now
    driven = changed  # by a pose or an increment: the sensor drives the target again
    if "rezero" in rd.events:
        att.target = np.array(pose_of(att.node), dtype=float)
        changed = True
    if driven:  # a rezero only puts the target on the node (as Engine.rezero does): a target
        att.passive = False  # made passive since the rezero was queued stays passive
    return changed


def solver_target(att: Attachment, priority: int | None = None):
    """The attachment's target as the solver takes it: 4x4 for a full pose, (3,) for a
    position, a kinematics Target for partial dof or a priority level."""
    if priority is None:
        if att.position_only and att.translation == 3:
            return att.target[:3, 3].copy()
        if att.translation == 3 and att.rotation == 3:
            return att.target.copy()
    from ..kinematics.constraints import Target
    if att.position_only and att.translation == 3:
        return Target(att.target[:3, 3].copy(), 3, 0, priority=priority or 0)
    return Target(att.target.copy(), att.translation, att.rotation, priority=priority or 0)


def dragged_targets(attachments: Iterable[Attachment], now: float, window: float) -> set[int]:
    """The active (not passive) targets being dragged: their sensor says so (`dragging`) or a
    reading moved them within `window` s; when none is, the most recently moved one (released, it
    still yields to the pins). Empty when no reading ever moved one."""
    active = [a for a in attachments if not a.passive]
    dragged = {a.node for a in active
               if getattr(a.sensor, "dragging", False) is True or now - a.moved_at <= window}
    if not dragged and active:
        last = max(active, key=lambda a: a.moved_at)
        if last.moved_at > float("-inf"):
            dragged = {last.node}
    return dragged


def solver_targets(attachments: Mapping[int, Attachment], before: set[int], dragged_now: Callable[[], set[int]],
                   poses: Callable[[], dict]) -> tuple[dict, set[int]]:
    """(the solver's targets, the nodes given the dragged level). With two or more active targets,
    the dragged ones (`dragged_now()`) get priority 1 and every other one is a pin (priority 0,
    held first); one dragged `before` and not any more becomes a pin where its node is (`poses()`:
    its unreachable remainder would otherwise pull the others away)."""
    active = {n: a for n, a in attachments.items() if not a.passive}
    if len(active) < 2:
        return {n: solver_target(a) for n, a in active.items()}, set()
    dragged = dragged_now()
    demoted = (before - dragged) & active.keys()
    if demoted:
        at = poses()
        for n in demoted:
            active[n].target = np.array(at[n], dtype=float)
    if not dragged or len(dragged) == len(active):
        return {n: solver_target(a) for n, a in active.items()}, dragged
    return {n: solver_target(a, 1 if n in dragged else 0) for n, a in active.items()}, dragged
