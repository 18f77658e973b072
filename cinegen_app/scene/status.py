"""Warning levels of the sensor constraints (status colours) and the singularity measure of the dragged task.

A constraint is "unreachable" when its target stays more than `WARN_ERROR_M` from the
node for `WARN_DELAY_S`, "limited" while it is dragged and the solver reports hitting a
limit, else "ok". `Singularity` measures the smallest singular value of the task the
operator is moving, relative to the rank the robot had when the task was first seen.
"""

from __future__ import annotations

import numpy as np

from ..kinematics.analysis import manipulability
from ..geometry import meshes

#: Target error above which a dragged link is shown as unreachable, m.
WARN_ERROR_M = 0.005
#: How long the error must last before the warning shows (a fast drag lags briefly), s.
WARN_DELAY_S = 0.3
STATUS_COLORS = {"ok": (60, 200, 90), "limited": meshes.WARNING_COLOR, "unreachable": meshes.ERROR_COLOR}


def warning_color(level: str) -> tuple[int, int, int] | None:
    """The tint of a node at `level` (None: its own colours)."""
    return None if level == "ok" else STATUS_COLORS[level]


def constraint_level(c, target: np.ndarray | None, pose: np.ndarray | None, solver_status,
                     now: float) -> str:
    """The warning level of constraint `c` (its `warn_since` is updated: the error must last)."""
    level = "ok"
    if target is not None and pose is not None:
        err = float(np.linalg.norm(target[:3, 3] - pose[:3, 3]))
        if err > WARN_ERROR_M:
            if c.warn_since is None:
                c.warn_since = now
            if now - c.warn_since >= WARN_DELAY_S:
                level = "unreachable"
        else:
            c.warn_since = None
        if level == "ok" and solver_status in ("limited", "stalled") and c.dragging:
            level = "limited"
    else:
        c.warn_since = None
    return level


def task_singular_values(J: np.ndarray) -> np.ndarray:
    """Singular values of a task Jacobian (descending)."""
    J = np.asarray(J, dtype=float)
    if J.size == 0:
        return np.zeros(0)
    return np.linalg.svd(J, compute_uv=False)


class Singularity:
    """The singularity measure of one robot's dragged task, with its reference rank."""

    def __init__(self) -> None:
        self.ref: dict[tuple, tuple[int, float]] = {}  # (node, #sv) -> (rank, sigma_min) at first sight
        self.sigma_now = 1.0  # the reference of the last measure() call

    def measure(self, sv: np.ndarray | None, node: int | None) -> tuple[float | None, float | None, int | None]:
        """(smallest singular value, manipulability, node) of a task with singular values `sv`
        (descending). Directions already singular when the task is first measured (a planar
        mechanism cannot move its point out of plane) are left out: the panel shows how much
        of the rank the robot had it is losing."""
        if sv is None or sv.size == 0:
            return None, None, node
        key = (node, int(sv.size))
        if key not in self.ref:
            top = float(sv[0]) if sv[0] > 0 else 0.0
            rank = int(np.sum(sv > max(1e-9, 1e-6 * top)))
            ref = float(sv[rank - 1]) if rank else 1.0
            self.ref[key] = (rank, ref)
        rank, ref = self.ref[key]
        self.sigma_now = ref
        use = sv[:max(rank, 1)]
        return float(np.min(use)), manipulability(use), node
