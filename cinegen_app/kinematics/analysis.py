"""Analysis for the GUI: singular values, manipulability, condition number, nearest-singular
direction, mobility, and the dragged task's state for the singularity guard and look-ahead.

All task Jacobians here are taken with locked and mimic joints removed and projected on the
null space of the loop closures (the motions the mechanism can actually make), like the
solver's. The rows come from the compiled kernels (as in the solver step), the decompositions
from numpy.
"""

from __future__ import annotations

import threading
import weakref
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from . import kernels
from .constraints import as_target, pack_loops
from .kernels.layout import TargetArrays, make_workspace

__all__ = ["TaskAnalysis", "loop_jacobian", "constrained_basis", "task_state", "TaskState", "task_jacobian", "analyse_task",
           "analyse", "mobility", "manipulability", "condition_number"]

#: Singular values below this count as zero (rank decisions).
RANK_TOL = 1e-9


@dataclass
class TaskAnalysis:
    """Dexterity of one task (a target's declared dof) at one configuration.

    singular_values: largest first (m or rad per unit joint motion).
    manipulability: product of the singular values (0 at a singularity).
    condition_number: largest / smallest (inf at a singularity).
    singular_task_direction: the task-space direction (in the target frame rows) that is
      hardest to move along (left singular vector of the smallest singular value).
    singular_joint_direction: the joint-space direction (order of kin.joints) producing it.
    rank: number of singular values above RANK_TOL.
    """

    singular_values: np.ndarray
    manipulability: float
    condition_number: float
    singular_task_direction: np.ndarray
    singular_joint_direction: np.ndarray
    rank: int


def manipulability(singular_values) -> float:
    s = np.asarray(singular_values, dtype=float)
    return float(np.prod(s)) if s.size else 0.0


def condition_number(singular_values) -> float:
    s = np.asarray(singular_values, dtype=float)
    if not s.size or s.min() <= 0:
        return float("inf")
    return float(s.max() / s.min())


def _free_mask(kin, locked) -> np.ndarray:
    free = ~kin.mimic_columns  # a mimic joint moves only with its master
    for j in (locked or {}):
        free[kin.joint_index[j]] = False
    return free


class _LoopRows:
    """One robot's packed loops and step buffers for the compiled calls below, one set per thread
    (the GUI's look-ahead and the engine's singularity guard call them many times a second)."""

    def __init__(self, kin) -> None:
        self.loops = pack_loops(kin)
        none = TargetArrays(np.zeros(0, dtype=np.int64), np.zeros((0, 4, 4)), np.zeros(0, dtype=np.int64),
                            np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64))
        self.ws = make_workspace(len(kin.nodes), kin.n, self.loops, none)
        self.Jn = np.zeros((6, kin.n))


# per thread: {kin: _LoopRows}, weak on the robot (a reloaded robot's buffers go with it)
_PER_THREAD = threading.local()


def _loop_rows(kin) -> _LoopRows:
    cache = getattr(_PER_THREAD, "rows", None)
    if cache is None:
        cache = _PER_THREAD.rows = weakref.WeakKeyDictionary()
    rows = cache.get(kin)
    if rows is None:
        rows = cache[kin] = _LoopRows(kin)
    return rows


def loop_jacobian(kin, q) -> np.ndarray:
    """All loop-closure rows stacked, (m, n) (empty without loops)."""
    rows = _loop_rows(kin)
    ws, loops = rows.ws, rows.loops
    q = np.array(q, dtype=float)  # a fresh C array of the bound kernels' type
    kernels.call_bound(kernels.fk, kin.arrays, q, ws.T)
    kernels.call_bound(kernels.loop_rows, kin.arrays, ws.T, loops, True, ws.J1, ws.v1, ws.lerr, ws.Ja, ws.Jb)
    return ws.J1.copy()


def constrained_basis(kin, q, locked=None, tol: float = RANK_TOL) -> np.ndarray:
    """Orthonormal basis (n, k) of the joint motions that keep loops closed and locks fixed."""
    free = _free_mask(kin, locked)
    D = np.eye(kin.n)[:, free]
    J1 = loop_jacobian(kin, q) @ D
    if J1.shape[0] == 0:
        return D
    _, s, Vt = np.linalg.svd(J1)
    rank = int((s > tol).sum())
    N = Vt[rank:].T
    return D @ N


class TaskState(NamedTuple):
    """One task at one configuration (`task_state`)."""

    jacobian: np.ndarray  # (rows, n), base frame, restricted to the constrained motions
    singular_values: np.ndarray  # its min(rows, n) singular values, largest first
    pose: np.ndarray  # base_T_node, 4x4


def task_state(kin, q, node, rows: int = 6, locked=None, tol: float = RANK_TOL) -> TaskState:
    """The first `rows` rows of `node`'s base-frame Jacobian restricted to the constrained motions,
    kin.jacobian(q, node)[:rows] @ B @ B.T with B = constrained_basis(kin, q, locked), its singular
    values and the node's pose, in one compiled call (`kernels.projected_task_jacobian`): the
    singularity look-ahead evaluates it dozens of times per refresh, the guard at every tick."""
    if node not in kin.index:
        raise ValueError(f"unknown node {node!r}")
    if not 0 < rows <= 6:
        raise ValueError(f"rows must be 1..6, not {rows}")
    r = _loop_rows(kin)
    ws = r.ws
    out = np.zeros((rows, kin.n))
    sv = np.zeros(min(rows, kin.n))
    k = kin.index[node]
    freef = _free_mask(kin, locked).astype(float)
    kernels.call_bound(kernels.projected_task_jacobian, kin.arrays, r.loops, np.array(kin._check_q(q)), k, rows, freef,
                 tol, ws.T, ws.J1, ws.v1, ws.lerr, ws.Ja, ws.Jb, r.Jn, out, sv)
    pose = np.eye(4)
    pose[:3] = ws.T[k]
    return TaskState(out, sv, pose)


def mobility(kin, q=None, locked=None, tol: float = RANK_TOL) -> int:
    """Degrees of freedom of the mechanism at q: free joints minus the rank of the loop rows."""
    q = kin.home() if q is None else q
    return int(constrained_basis(kin, q, locked, tol).shape[1])


def task_jacobian(kin, q, node, target=None, locked=None) -> np.ndarray:
    """Rows of one task (declared dof of `target`, default full pose at the current pose)
    restricted to the constrained motions: J_task @ basis @ basis.T, (m, n)."""
    if target is None:
        target = kin.forward(q)[node]
    tg = as_target(target)
    Rt = tg.pose[:3, :3]
    Jn = kin.jacobian(q, node)
    lin, ang = Rt.T @ Jn[:3], Rt.T @ Jn[3:]
    rot = {3: ang, 2: ang[:2], 1: ang[2:], 0: ang[:0]}[tg.rotation]  # the target rows' dof
    J = np.vstack([lin[:tg.translation], rot])
    B = constrained_basis(kin, q, locked)
    return J @ B @ B.T


def analyse_task(kin, q, node, target=None, locked=None) -> TaskAnalysis:
    """Singular values and derived measures of one target's task at q."""
    J = task_jacobian(kin, q, node, target, locked)
    m = J.shape[0]
    if m == 0:
        z = np.zeros(0)
        return TaskAnalysis(z, 0.0, float("inf"), z, np.zeros(kin.n), 0)
    U, s, Vt = np.linalg.svd(J, full_matrices=True)
    k = min(m, kin.n)
    s_full = np.zeros(m)
    s_full[:k] = s[:k]
    i = m - 1  # smallest (zero if m > n)
    task_dir = U[:, i]
    joint_dir = Vt[i] if i < Vt.shape[0] and i < k else np.zeros(kin.n)
    return TaskAnalysis(s_full, manipulability(s_full), condition_number(s_full), task_dir,
                        joint_dir, int((s_full > RANK_TOL).sum()))


def analyse(kin, q, targets, locked=None) -> dict:
    """{node: TaskAnalysis} for every target (4x4, (3,) or Target)."""
    return {node: analyse_task(kin, q, node, tg, locked) for node, tg in (targets or {}).items()}
