"""Constraint rows as small objects: loop closures, targets, locked joints.

Each object gives `residual(kin, q)` (what must become zero) and `jacobian(kin, q)` (its
derivative with respect to q, rows matching the residual), in plain numpy on the model's
own forward kinematics and Jacobians (`Kinematics.forward_reference` / `jacobian_reference`,
no compiled code). They are the readable reference: the solver's compiled kernels build the
same rows from flat arrays (`pack_loops` / `pack_targets`), and the tests check both against
each other and against finite differences.

Priorities (highest first): loops, locked joints, targets (by their own `Target.priority`
level, 0 first), then the secondary objective.

Targets declare the dof they drive, like a sensor (`translation 3 rotation 0` is position
only). Rows are expressed in the *target* frame: `translation=k` keeps the first k target
axes (x, then y, then z); `rotation=3` is the full orientation, `rotation=2` aligns the
node's z axis with the target's z (free spin about it), `rotation=1` only the rotation
about the target's z axis, `rotation=0` none.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .kernels.layout import LOOP_KIND_CODES, LOOP_ROW_COUNT, LoopArrays, TargetArrays
from ..rotations import matrix_to_rotvec
from .transforms import axis_error, nearest_rotation, so3_log

__all__ = ["Target", "LoopClosure", "TargetTask", "LockedJoint", "as_target", "pack_targets",
           "pack_loops", "LOOP_KIND_CODES"]


#: Target coordinates beyond this (m) are clipped, so targets "at infinity" stay finite.
TARGET_CLIP_M = 1e6


@dataclass
class Target:
    """A target for one node: a 4x4 pose (base frame, m) or a position (3,), and the dof it drives.

    translation: 0-3 translational dof (first k axes of the target frame).
    rotation: 0-3 (3 full orientation, 2 z-axis pointing, 1 rotation about the target z).
    A (3,) position means translation=3, rotation=0 whatever is given.
    priority: the target's level among targets, an integer >= 0 (0, the default, first): a target
    moves only in the null space of the loops and of every target with a smaller number (pins
    hold, the dragged target gets what the mechanism has left). Only the order matters: levels
    0 and 5 act as 0 and 1; every target on one level is the plain task-priority solve.
    """

    pose: np.ndarray
    translation: int = 3
    rotation: int = 3
    priority: int = 0


def as_target(value, clip_m: float = TARGET_CLIP_M) -> Target:
    """Validate and normalise a target given as 4x4, (3,), or `Target`; returns a `Target` with a
    clean 4x4 pose (rotation re-orthonormalised, position clipped to +-clip_m).

    Raises ValueError for NaN, a non-finite rotation, a wrong shape or dof out of 0..3.
    """
    prio = 0
    if isinstance(value, Target):
        pose, nt, nr = value.pose, int(value.translation), int(value.rotation)
        prio = check_priority(value.priority)
    else:
        pose, nt, nr = value, 3, 3
    arr = np.asarray(pose, dtype=float)
    if arr.shape == (3,):
        nr = 0
        full = np.eye(4)
        full[:3, 3] = arr
        arr = full
    elif arr.shape == (4, 4):
        arr = arr.copy()
    else:
        raise ValueError(f"a target must be a 4x4 pose or a 3-vector position, not shape {arr.shape}")
    if not (0 <= nt <= 3 and 0 <= nr <= 3):
        raise ValueError(f"target dof must be 0-3 (translation={nt}, rotation={nr})")
    if np.isnan(arr).any():
        raise ValueError("target contains NaN")
    R = arr[:3, :3]
    if not np.isfinite(R).all():
        raise ValueError("target rotation is not finite")
    if np.abs(R.T @ R - np.eye(3)).max() > 1e-9 or np.linalg.det(R) < 0:
        if np.abs(R).max() == 0.0:
            raise ValueError("target rotation is all zeros")
        arr[:3, :3] = nearest_rotation(R)
    arr[:3, 3] = np.clip(arr[:3, 3], -clip_m, clip_m)
    arr[3] = (0.0, 0.0, 0.0, 1.0)
    return Target(arr, nt, nr, prio)


def check_priority(value, node=None) -> int:
    """A target's priority level as an int >= 0; ValueError (naming the node) otherwise."""
    where = "" if node is None else f" of node {node!r}"
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise ValueError(f"target priority{where} must be an integer >= 0, not {value!r}")
    if value < 0:
        raise ValueError(f"target priority{where} must be >= 0, not {value}")
    return int(value)


def priority_ranks(priorities) -> list[int]:
    """Priority values -> levels 0..NL-1 without gaps, order kept (the kernels' contract)."""
    order = {p: rank for rank, p in enumerate(sorted(set(priorities)))}
    return [order[p] for p in priorities]


class LoopClosure:
    """Nodes a and b of a cut loop must coincide: rigid (6 rows), revolute (origins + z axes, 5),
    spherical (origins, 3). Residual: [p_b - p_a; rotation of b relative to a (rigid: 3 comps,
    revolute: the z-axis misalignment along x_a and y_a)]."""

    priority = 0

    def __init__(self, a: int, b: int, kind: str = "rigid"):
        if kind not in LOOP_KIND_CODES:
            raise ValueError(f"unknown loop kind {kind!r}")
        self.a, self.b, self.kind = a, b, kind
        self.rows = LOOP_ROW_COUNT[kind]

    def residual(self, kin, q) -> np.ndarray:
        poses = kin.forward_reference(q)
        A, B = poses[self.a], poses[self.b]
        e = [B[:3, 3] - A[:3, 3]]
        if self.kind == "rigid":
            e.append(so3_log(B[:3, :3] @ A[:3, :3].T))
        elif self.kind == "revolute":
            w = axis_error(A[:3, 2], B[:3, 2])
            e.append(np.array([A[:3, 0] @ w, A[:3, 1] @ w]))
        return np.concatenate(e)

    def jacobian(self, kin, q) -> np.ndarray:
        dJ = kin.jacobian_reference(q, self.b) - kin.jacobian_reference(q, self.a)
        if self.kind == "rigid":
            return dJ
        if self.kind == "spherical":
            return dJ[:3]
        A = kin.forward_reference(q)[self.a]
        return np.vstack([dJ[:3], A[:3, 0] @ dJ[3:], A[:3, 1] @ dJ[3:]])

    def errors(self, kin, q) -> tuple[float, float]:
        """(position error m, rotation error rad) of this closure."""
        poses = kin.forward_reference(q)
        A, B = poses[self.a], poses[self.b]
        pos = float(np.linalg.norm(B[:3, 3] - A[:3, 3]))
        if self.kind == "rigid":
            # the hand-written log (tested against scipy's): an engine process never loads scipy
            rot = float(np.linalg.norm(matrix_to_rotvec(B[:3, :3] @ A[:3, :3].T)))
        elif self.kind == "revolute":
            rot = float(np.linalg.norm(axis_error(A[:3, 2], B[:3, 2])))
        else:
            rot = 0.0
        return pos, rot


class TargetTask:
    """Drive `node` toward `target` on the declared dof. Residual = target - current, in the target
    frame (unclamped; the solver clamps its step)."""

    priority = 2

    def __init__(self, node: int, target):
        self.node = node
        self.target = as_target(target)
        self.rows = self.target.translation + self.target.rotation

    def residual(self, kin, q) -> np.ndarray:
        X = kin.forward_reference(q)[self.node]
        P = self.target.pose
        Rt = P[:3, :3]
        nt, nr = self.target.translation, self.target.rotation
        e = [(Rt.T @ (P[:3, 3] - X[:3, 3]))[:nt]]
        if nr == 3:
            e.append(Rt.T @ so3_log(Rt @ X[:3, :3].T))
        elif nr == 2:
            e.append((Rt.T @ axis_error(X[:3, 2], Rt[:, 2]))[:2])
        elif nr == 1:
            e.append((Rt.T @ so3_log(Rt @ X[:3, :3].T))[2:])
        return np.concatenate(e)

    def jacobian(self, kin, q) -> np.ndarray:
        J = kin.jacobian_reference(q, self.node)
        Rt = self.target.pose[:3, :3]
        nt, nr = self.target.translation, self.target.rotation
        rows = [(Rt.T @ J[:3])[:nt]]
        if nr == 3:
            rows.append(Rt.T @ J[3:])
        elif nr == 2:
            rows.append((Rt.T @ J[3:])[:2])
        elif nr == 1:
            rows.append((Rt.T @ J[3:])[2:])
        return np.vstack(rows)


class LockedJoint:
    """Joint `joint` is held at `value` exactly: the solver removes it from the variables."""

    priority = 1

    def __init__(self, joint: int, value: float):
        if not math.isfinite(float(value)):
            raise ValueError(f"locked value of joint {joint} is not finite: {value!r}")
        self.joint, self.value = joint, float(value)


def pack_loops(kin) -> LoopArrays:
    """The loops as flat arrays (node index a, node index b, kind code) for the kernels."""
    loops = kin.robot.loops
    la = np.array([kin.index[lp.a] for lp in loops], dtype=np.int64)
    lb = np.array([kin.index[lp.b] for lp in loops], dtype=np.int64)
    lk = np.array([LOOP_KIND_CODES[lp.kind] for lp in loops], dtype=np.int64)
    return LoopArrays(la, lb, lk)


def pack_targets(kin, targets, clip_m: float = TARGET_CLIP_M) -> TargetArrays:
    """The targets as flat arrays (node index, 4x4 pose, translation dof, rotation dof, level).

    Same validation as `as_target` (NaN -> ValueError, rotation re-orthonormalised, position
    clipped), done in one compiled pass over all targets.
    """
    n_t = len(targets) if targets else 0
    ti = np.empty(n_t, dtype=np.int64)
    tp = np.empty((n_t, 4, 4))
    tnt = np.empty(n_t, dtype=np.int64)
    tnr = np.empty(n_t, dtype=np.int64)
    prio = []
    if n_t:
        index = kin.index
        for t, (node, value) in enumerate(targets.items()):
            idx, pose, nt, nr = target_entry(kin, index, node, value)
            prio.append(check_priority(value.priority, node) if isinstance(value, Target) else 0)
            if pose.shape == (4, 4):
                tp[t] = pose
            elif pose.shape == (3,):
                tp[t] = _EYE4
                tp[t, :3, 3] = pose
                nr = 0
            else:
                raise ValueError(f"a target must be a 4x4 pose or a 3-vector position, not shape {pose.shape}")
            ti[t] = idx
            tnt[t] = nt
            tnr[t] = nr
        sanitize_or_raise(tp, targets, clip_m)
    return TargetArrays(ti, tp, tnt, tnr, np.array(priority_ranks(prio), dtype=np.int64))


def target_entry(kin, index, node, value):
    """(node index, pose array, translation dof, rotation dof) of one `targets` item, validated
    (unknown node, dof outside 0-3); the pose's shape is checked by the caller."""
    idx = index.get(node)
    if idx is None:
        raise ValueError(f"target on unknown node {node!r} (nodes: {kin.nodes})")
    if isinstance(value, Target):
        pose, nt, nr = value.pose, int(value.translation), int(value.rotation)
        if not (0 <= nt <= 3 and 0 <= nr <= 3):
            raise ValueError(f"target dof must be 0-3 (translation={nt}, rotation={nr})")
    else:
        pose, nt, nr = value, 3, 3
    if type(pose) is not np.ndarray:
        pose = np.asarray(pose, dtype=float)
    return idx, pose, nt, nr


def sanitize_or_raise(tp, targets, clip_m: float = TARGET_CLIP_M) -> None:
    """Compiled in-place validation of packed target poses (re-orthonormalise, clip); a NaN or a
    degenerate rotation raises ValueError naming the node."""
    from .kernels import sanitize_targets
    raise_bad_target(sanitize_targets(tp, clip_m), targets)


def raise_bad_target(code: int, targets) -> None:
    """Raise the ValueError of a `sanitize_targets` code (0: nothing to raise)."""
    if code != 0:
        node = list(targets)[abs(int(code)) - 1]
        if code > 0:
            raise ValueError(f"target of node {node} contains NaN")
        raise ValueError(f"target rotation of node {node} is not finite or all zeros")


_EYE4 = np.eye(4)
