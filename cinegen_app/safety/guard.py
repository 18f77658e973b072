"""The engine's singularity guard: each drag increment scaled along the approach direction, in the chosen mode.

    guard = SingularityGuard(kin, solver)       # engine.set_step_guard(guard)
    guard.mode = "stop at the threshold"        # one of scaling.MODES
    guard.update(node, prediction, rows)        # the GUI thread, a few times a second

The GUI thread predicts (`lookahead.predict_singularity`) and hands the prediction over; the
engine thread calls `filter(q, targets)` before each step and `accept(q0, q1)` after it. The
guard keeps a *filtered target* F for the dragged node. Each tick the increment d = target - F
is split along the unit approach direction u (task space): the part across u passes at once,
the approaching part c = u . d > 0 advances by at most f x V_MAX x dt, f = `scale_factor`(sigma_min)
(1 above the lower threshold: no change, the whole increment passes). "slow down" caps the
approach speed to f x V_MAX, "stop at the threshold" brings it to 0 at the hard threshold and
rejects a step ending below it with a smaller sigma_min (`accept_step`), "pass through (damped)"
scales nothing and raises the solver's damping (`pass_through_damping`). Only while the
prediction says sigma_min is under `lower` or the singularity is predicted within `warn_time`
does the guard compute anything per tick.
"""

from __future__ import annotations

import threading

import numpy as np

from ..rotations import matrix_to_rotvec, rotvec_to_matrix
from ..kinematics.analysis import task_state
from .scaling import MODES, accept_step, pass_through_damping, scale_factor

__all__ = ["SingularityGuard", "DragVelocity", "task_jacobian_base", "V_MAX", "LOWER", "HARD"]

#: Approach speed at factor 1 (m/s or rad/s along the approach direction).
V_MAX = 0.5
#: A filtered target within this of the wanted one (m, and rotation matrix entries) is the wanted
#: one: `filter` then returns the targets it was given, so that the engine can tell a target held
#: back (it keeps stepping toward the wanted one, tick by tick) from one let through.
SAME_TARGET = 1e-9
#: Default thresholds on sigma_min of the dragged task (m or rad per rad).
LOWER = 0.1
HARD = 0.02
#: Largest damping in "pass through (damped)".
PASS_MAX_DAMPING = 0.1


def task_jacobian_base(kin, q, node, rows: int, locked=None) -> np.ndarray:
    """The dragged task's Jacobian in the base frame: the node's first `rows` rows (3:
    position, 6: full pose), for closed loops restricted to the loop-constrained motions."""
    return task_state(kin, q, node, rows, locked).jacobian


class SingularityGuard:
    """Scales the dragged node's increments near a singularity (see the module)."""

    def __init__(self, kin, solver=None, lower: float = LOWER, hard: float = HARD, mode: str = MODES[0],
                 warn_time: float = 1.0, period: float = 1.0 / 500.0):
        self.kin = kin
        self.period = float(period)  # the engine's tick: the shortest dt a tick accounts for
        self.solver = solver
        self.lower = float(lower)
        self.hard = float(hard)
        self.mode = mode
        self.warn_time = float(warn_time)
        self._lock = threading.Lock()
        self._node: int | None = None
        self._rows = 3
        self._dir: np.ndarray | None = None
        self._approaching = False
        self._near = False
        self._sigma0 = np.inf
        self._base_damping = None if solver is None else float(solver.options.max_damping)
        self.factor = 1.0  # the latest factor (display)
        self.revision = 0  # bumped by every update() (an engine in another process copies the state)

    # -- GUI thread ---------------------------------------------------------------------------
    def update(self, node: int | None, prediction=None, rows: int = 3) -> None:
        """The latest prediction for the dragged `node` (None: nothing dragged)."""
        with self._lock:
            self.revision += 1
            self._node = node
            self._rows = int(rows)
            if prediction is None:
                self._near = False
                return
            # the approach direction, then u_min orthogonalised against it (near a wrist
            # singularity they differ: both are held, or the unscaled u_min part whips the wrist)
            a = np.asarray(prediction.approach_direction, dtype=float)
            b = np.asarray(prediction.direction, dtype=float)
            basis, _ = np.linalg.qr(np.stack([a, b], axis=1))
            keep = [0] + ([1] if abs(float(np.linalg.qr(np.stack([a, b], axis=1))[1][1, 1])) > 1e-6 else [])
            signs = [1.0, 1.0 if float(basis[:, 1] @ b) >= 0 else -1.0]
            self._dir = np.stack([basis[:, k] * signs[k] for k in keep])
            self._approaching = bool(prediction.approaching)
            self._near = prediction.sigma_min < self.lower * 1.5 or prediction.time < self.warn_time

    def snapshot(self) -> tuple:
        """What `update` left (node, rows, directions, approaching, near), for `restore`."""
        with self._lock:
            return (self._node, self._rows, None if self._dir is None else self._dir.copy(),
                    self._approaching, self._near)

    def restore(self, state: tuple) -> None:
        """Take another guard's `snapshot` (the guard of an engine in another process)."""
        with self._lock:
            self.revision += 1
            self._node, self._rows, self._dir, self._approaching, self._near = state

    # -- engine thread ------------------------------------------------------------------------
    def filter(self, q, targets):
        """The targets with the dragged node's increment scaled: a new dict when a target is held
        back, else the very `targets` given."""
        if self.mode not in MODES:
            raise ValueError(f"singularity mode must be one of {MODES}, not {self.mode!r}")
        with self._lock:
            node, rows, u, near = self._node, self._rows, self._dir, self._near
            approaching = self._approaching
        dt = self.period  # a tick's share (an early tick, woken by a reading, creeps less)
        if node is None or node not in targets or not near or u is None or u.shape[1] != rows:
            self._restore_damping()
            return targets
        task = task_state(self.kin, q, node, rows)
        sig = float(task.singular_values[-1])
        self._sigma0 = sig
        if self.solver is not None:  # every mode: damping grows below `lower` (no whip)
            damping = max(self._base_damping or 0.0, pass_through_damping(sig, self.lower, PASS_MAX_DAMPING))
            if self.solver.options.max_damping != damping:
                self.solver.options.max_damping = damping
        if self.mode == MODES[2]:
            return targets
        f = scale_factor(sig, self.lower, self.hard, self.mode) if approaching else 1.0
        self.factor = f
        raw = targets[node]
        cur = task.pose
        T = _as_pose(raw, cur)
        d = np.zeros(rows)
        d[:3] = T[:3, 3] - cur[:3, 3]
        if rows == 6:
            d[3:] = matrix_to_rotvec(T[:3, :3] @ cur[:3, :3].T)
        if f < 1.0:
            for un in u:  # orthonormal directions (approach, then u_min)
                c = float(un @ d)
                if c > 0.0:  # approaching along it: capped
                    d = d + (min(c, f * V_MAX * dt) - c) * un
            nd = float(np.linalg.norm(d))
            if nd > V_MAX * dt:  # the rest catches up at V_MAX at most (no lunge after a hold)
                d *= V_MAX * dt / nd
        F = cur.copy()
        F[:3, 3] += d[:3]
        F[:3, :3] = (rotvec_to_matrix(d[3:]) @ cur[:3, :3]) if rows == 6 else T[:3, :3]
        if np.abs(F - T).max() <= SAME_TARGET:
            return targets  # nothing held back: the caller sees the very targets it gave
        out = dict(targets)
        out[node] = F[:3, 3].copy() if _is_position(raw) else _replace_pose(raw, F)
        return out

    def accept(self, q0, q1) -> bool:
        """False in "stop at the threshold" for a step ending below the hard threshold with a
        smaller sigma_min than it started with."""
        with self._lock:
            node, rows, near = self._node, self._rows, self._near
        if self.mode != MODES[1] or node is None or not near or not np.isfinite(self._sigma0):
            return True
        after = float(task_state(self.kin, q1, node, rows).singular_values[-1])
        ok = accept_step(self._sigma0, after, self.hard, self.mode)
        return ok

    def _restore_damping(self) -> None:
        if self.solver is not None and self._base_damping is not None \
                and self.solver.options.max_damping != self._base_damping:
            self.solver.options.max_damping = self._base_damping


class DragVelocity:
    """The drag velocity of a target from its recent history (task space, base frame): the
    displacement over the last `window` seconds divided by the time it took (position rows,
    then the rotation vector of the orientation change for 6 rows)."""

    def __init__(self, window: float = 0.3):
        self.window = float(window)
        self.samples: list[tuple[float, np.ndarray]] = []

    def add(self, t: float, pose) -> None:
        self.samples.append((float(t), np.asarray(pose, dtype=float).copy()))
        while len(self.samples) > 2 and t - self.samples[1][0] >= self.window:
            self.samples.pop(0)

    def clear(self) -> None:
        self.samples.clear()

    def velocity(self, rows: int) -> np.ndarray:
        """(rows,) velocity; zeros with fewer than two samples."""
        if len(self.samples) < 2 or self.samples[-1][0] <= self.samples[0][0]:
            return np.zeros(rows)
        (t0, A), (t1, B) = self.samples[0], self.samples[-1]
        v = np.zeros(rows)
        v[:3] = (B[:3, 3] - A[:3, 3]) / (t1 - t0)
        if rows == 6:
            v[3:] = matrix_to_rotvec(B[:3, :3] @ A[:3, :3].T) / (t1 - t0)
        return v


def _is_position(value) -> bool:
    return isinstance(value, np.ndarray) and value.shape == (3,)


def _as_pose(value, current: np.ndarray) -> np.ndarray:
    """A 4x4 of a target value (a 3-vector, or a Target holding one: the current orientation;
    a Target: its pose)."""
    pose = np.asarray(getattr(value, "pose", value), dtype=float)
    if pose.shape == (3,):
        T = current.copy()
        T[:3, 3] = pose
        return T
    return pose


def _replace_pose(value, F: np.ndarray):
    """`value` with its pose moved to F (a position-only Target keeps a 3-vector)."""
    if hasattr(value, "pose") and not isinstance(value, np.ndarray):
        from dataclasses import replace
        pose = F[:3, 3].copy() if np.shape(value.pose) == (3,) else F.copy()
        try:
            return replace(value, pose=pose)
        except TypeError:
            return type(value)(pose, value.translation, value.rotation, priority=getattr(value, "priority", 0))
    return F.copy()
