"""The solver's collision model: shapes, allowed-collision matrix and obstacles of one robot, and the avoiding step.

    model = CollisionModel(kin)                 # shapes and matrix: once per robot build
    model.set_obstacles(doc.obstacles)          # document / GUI obstacles (repacks the arrays)
    q_new, report = model.avoid(solver, q0, free, locked, q_step, key, max_halvings)

The solver's `limit.CollisionLimit` runs `avoid` on each plain compiled step: the collision rows at
q0 (compiled `rows.collision_rows`), the least-change projection of the step onto them inside
the loop null space with the joint limits as bounds (compiled `projection.project_step`), the
second-order check (the step is halved while a pair would end more than 0.1 mm inside its margin
and closer than where it started) and, with loops, a few loop-closing iterations. It is `step.avoid_step` (the
readable reference) with every buffer allocated once and the compiled entry points bound once
(`kinematics.kernels.bind`); the rows computed by the check at the new q serve the next step
when it starts from there (a drag), so a step evaluates the rows about once.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass

import numpy as np

from ..kinematics import kernels
from ..kinematics.kernels import plain
from .acm import CollisionMatrix, allowed_collision_matrix
from .bundle import CollisionArrays, pack
from .kernel import avoid_kernel
from .projection import project_step
from .rows import check_parameters, collision_rows
from .shapes import node_shapes
from .step import loop_row_basis

__all__ = ["CollisionModel", "CollisionReport", "ACM_SAMPLES", "ACM_SAMPLES_LOOPS", "declares_shapes",
           "wants_avoidance", "loop_closer"]

#: Random samples of the allowed-collision matrix (serial and tree robots).
ACM_SAMPLES = 1000
#: The same for closed-loop robots (each sample is first closed by the solver).
ACM_SAMPLES_LOOPS = 100


_building = threading.local()  # set while a model is built (its matrix samples solve the robot)


def wants_avoidance(kin) -> bool:
    """Default of the collision limit (`Solver.step(avoid=None)`) before any model exists: the
    robot declares shapes or has obstacles of its own (never while a model is being built)."""
    if getattr(_building, "active", False):
        return False
    robot = kin.robot
    return declares_shapes(robot) or bool(robot.obstacles)


def loop_closer(kin, max_iterations: int = 50):
    """q -> q with the loops closed by a plain solver (no limits), None when they do not close:
    what the allowed-collision matrix closes its random samples of a closed-loop robot with."""
    from ..kinematics.solver import Solver

    solver = Solver(kin)

    def close(q):
        res = solver.solve(q, {}, max_iterations=max_iterations)
        return res.q if res.status == "converged" else None

    return close


def declares_shapes(robot) -> bool:
    """Whether the robot's file (RAFF `collision`, URDF `<collision>`) gives collision shapes."""
    nodes = [robot.base, *robot.links.values(), *robot.frames.values()]
    return any(getattr(n, "collision", None) for n in nodes)


@dataclass(frozen=True)
class CollisionReport:
    """The collision side of a step (`SolveResult.collision`), at the returned q.

    distance: the closest checked pair's surface distance, m (inf without pairs; for pairs
    farther than the cutoff a lower bound); pair: its node ids (b = -1 for an obstacle);
    obstacle: the obstacle's id (None for a self-collision pair); witness_a / witness_b: the
    closest points in the base frame (zeros beyond the cutoff); rows: inequality rows at the
    start of the step; active: constraints active in the projection (-1: the safety net scaled
    the step); halvings: second-order halvings; changed: the rows changed the step."""

    distance: float
    pair: tuple[int, int] | None
    obstacle: int | None
    witness_a: np.ndarray
    witness_b: np.ndarray
    rows: int = 0
    active: int = 0
    halvings: int = 0
    changed: bool = False


class _NoBasis(dict):
    """(0, n) empty loop-row bases by n (the compiled step's Bn without loops)."""

    def __missing__(self, n):
        self[n] = np.zeros((0, n))
        return self[n]


_NO_BASIS = _NoBasis()


class _Rows:
    """Row buffers of one packed arrays bundle, and the q they were last evaluated at."""

    def __init__(self, kin, arrays: CollisionArrays):
        P, n = arrays.n_pairs, kin.n
        self.arrays = arrays
        self.T = np.zeros((len(kin.nodes), 3, 4))
        self.A = np.zeros((P, n))
        self.b = np.zeros(P)
        self.dist = np.zeros(P)
        self.wit = np.zeros((P, 9))
        self.active = np.zeros(P, dtype=np.int64)
        self.m = 0
        self.old = np.zeros(P)  # the compiled step's buffers (kernel.avoid_kernel)
        self.out = np.zeros(n)
        self.dq = np.zeros(n)
        self.q_new = np.zeros(n)
        self.info = np.zeros(6)
        self.q: np.ndarray | None = None
        self.qb = b""  # q.tobytes(): the cache test
        self.key: tuple | None = None  # (d_influence, d_safety, xi, cutoff) of the rows


class CollisionModel:
    """One robot's collision model for its solver (thread-safe obstacle changes)."""

    def __init__(self, kin, obstacles=(), samples: int | None = None, seed: int = 0):
        self.kin = kin
        robot = kin.robot
        self.declared = declares_shapes(robot)
        if samples is None:
            samples = ACM_SAMPLES_LOOPS if kin.loops else ACM_SAMPLES
        nested = getattr(_building, "active", False)
        _building.active = True
        try:
            self.shapes = node_shapes(robot)
            self.matrix: CollisionMatrix = allowed_collision_matrix(
                kin, self.shapes, samples, seed, close_loops=loop_closer(kin) if kin.loops else None)
        finally:
            _building.active = nested
        self._lock = threading.Lock()  # serialises repacking; steps read `self._cur` once
        self._extra: list = []
        self._cur: _Rows | None = None
        self._entries: dict = {}
        self._lo, self._hi = kin.arrays.lo, kin.arrays.hi
        self._mimic = bool(kin.mimic)
        self.set_obstacles(obstacles)

    # -- obstacles ----------------------------------------------------------------------------
    @property
    def obstacles(self) -> list:
        """The robot's own obstacles, then those given by `set_obstacles` (document, GUI)."""
        return list(self.kin.robot.obstacles) + list(self._extra)

    @property
    def arrays(self) -> CollisionArrays:
        return self._cur.arrays

    def set_obstacles(self, obstacles) -> None:
        """Replace the extra obstacles (the robot's own stay) and repack the arrays; a step
        running meanwhile finishes with the old ones, the next uses the new ones."""
        with self._lock:
            extra = list(obstacles)
            arrays = pack(self.kin, self.shapes, list(self.kin.robot.obstacles) + extra, self.matrix.checked)
            self._extra = extra
            self._cur = _Rows(self.kin, arrays)  # one reference assignment: atomic for readers

    @property
    def active_by_default(self) -> bool:
        """Avoidance is on by default when the file declares shapes or there are obstacles."""
        return self.declared or bool(self.obstacles)

    # -- compiled pieces ----------------------------------------------------------------------
    def _call(self, kernel, *args):
        """kernel(*args) through its entry point bound on the first call (`kernels.bind`); its
        plain-Python twin while the kernel's group compiles in the background (`kernels.plain`)."""
        if plain.use_plain(kernel, args):
            return plain.plain(kernel)(*args)
        entry = self._entries.get(kernel)
        if entry is None:
            entry = self._entries[kernel] = kernels.bind(kernel, *args)
        return entry(*args)

    def _evaluate(self, R: _Rows, q: np.ndarray, key: tuple) -> None:
        kin, a = self.kin, R.arrays
        self._call(kernels.fk, kin.arrays, q, R.T)
        R.m = int(self._call(collision_rows, R.T, kin.arrays.parent, kin.arrays.jtype, kin.arrays.qidx, a.snode, a.sp, a.srad,
                             a.okind, a.opose, a.osize, a.pa, a.pb, a.ptype, key[0], key[1], key[2], key[3],
                             R.A, R.b, R.dist, R.wit, R.active))
        R.q = q.copy()
        R.qb = q.tobytes()
        R.key = key

    def rows_at(self, q, d_influence: float, d_safety: float, xi: float, cutoff: float,
                R: _Rows | None = None) -> _Rows:
        """The rows at q (reused when the last evaluation was at exactly this q and options) in
        the buffers R (default: the current arrays')."""
        R = self._cur if R is None else R
        key = (float(d_influence), float(d_safety), float(xi), max(float(cutoff), float(d_influence)))
        if R.key != key or R.qb != q.tobytes():
            check_parameters(key[0], key[1], key[2])
            self._evaluate(R, np.ascontiguousarray(q, dtype=float), key)
        return R

    def report(self, R: _Rows, rows: int = 0, active: int = 0, halvings: int = 0,
               changed: bool = False, k: int | None = None) -> CollisionReport:
        a = R.arrays
        if a.n_pairs == 0:
            z = np.zeros(3)
            return CollisionReport(float("inf"), None, None, z, z, rows, active, halvings, changed)
        if k is None:
            k = int(np.argmin(R.dist))
        na, nb = a.pnode[k].tolist()
        obstacle = a.obstacle_ids[int(a.pb[k])] if a.ptype[k] == 1 else None
        w = R.wit[k].copy()
        return CollisionReport(float(R.dist[k]), (na, nb), obstacle, w[0:3], w[3:6], rows, active, halvings,
                               changed)

    def _avoid_compiled(self, R: _Rows, q0, free, q_step, key, max_halvings: int):
        """`avoid` in one compiled call (`kernel.avoid_kernel`; no loops, no mimic joints)."""
        have = R.key == key and R.qb == q0.tobytes()
        a = R.arrays
        info = R.info
        self._call(avoid_kernel, self.kin.arrays, q0, q_step, R.dq, free, self._lo, self._hi, _NO_BASIS[self.kin.n], 0,
                   a.snode, a.sp, a.srad, a.okind, a.opose, a.osize, a.pa, a.pb, a.ptype,
                   key[0], key[1], key[2], key[3], max_halvings, have,
                   R.T, R.A, R.b, R.dist, R.wit, R.active, R.old, R.out, R.q_new, info)
        q_new = R.q_new.copy()
        R.q, R.qb, R.key, R.m = q_new, q_new.tobytes(), key, int(info[5])
        return q_new, self.report(R, int(info[0]), int(info[1]), int(info[2]), info[3] != 0.0,
                                         int(info[4]) if info[4] >= 0 else None)

    def clip(self, q: np.ndarray) -> np.ndarray:
        """q within the joint limits (mimic joints from their masters): `Kinematics.clip`, cheaper."""
        return self._clip(q)

    def _clip(self, q: np.ndarray) -> np.ndarray:
        if self._mimic:
            return np.ascontiguousarray(self.kin.clip(q))
        return np.minimum(np.maximum(q, self._lo), self._hi)

    # -- the avoiding step --------------------------------------------------------------------
    def avoid(self, solver, q0: np.ndarray, free: np.ndarray, locked, q_step: np.ndarray, key: tuple,
              max_halvings: int) -> tuple[np.ndarray, CollisionReport]:
        """(q after the projected step from q0, the report at that q). free: 1.0 / 0.0 per
        joint (locked and mimic joints 0); q_step: the plain step's result (dq = q_step - q0);
        key: (d_influence, d_safety, xi, cutoff), checked (`rows.check_parameters`); solver:
        re-closes the loops."""
        kin = self.kin
        cur = self._cur  # one arrays bundle for the whole step (set_obstacles may swap it)
        if not kin.loops and not self._mimic:
            return self._avoid_compiled(cur, q0, free, q_step, key, max_halvings)
        dq = np.ascontiguousarray((q_step - q0) * free)
        R = self.rows_at(q0, *key, R=cur)
        key = R.key
        n = kin.n
        out = np.zeros(n)
        active = 0
        if R.m:  # (without rows the plain step stands; the second-order check below still runs)
            Bn = loop_row_basis(kin, q0, free) if kin.loops else np.zeros((0, n))
            lo = self._lo - q0
            hi = self._hi - q0
            active = int(self._call(project_step, R.A, R.b, R.m, dq, Bn, Bn.shape[0], free, lo, hi, out))
        else:
            out[:] = dq
        rows = R.m
        # each pair may not end closer than this: 0.1 mm inside its margin, or where it is when
        # it is deeper (it may not approach then: no creep over many steps)
        ds = key[1] - 1e-4
        floor = np.minimum(R.dist, ds)
        halvings = 0
        while True:
            q_new = self._clip(q0 + out)
            R = self.rows_at(q_new, *key, R=cur)
            if R.dist.size == 0 or np.all(R.dist >= floor):
                break
            if halvings >= max_halvings:
                q_new = q0.copy()
                R = self.rows_at(q_new, *key, R=cur)
                break
            out *= 0.5
            halvings += 1
        changed = out.tobytes() != dq.tobytes()
        if kin.loops and changed:
            fixed = {j: q_new[kin.joint_index[j]] for j in (locked or {})}
            q_new = solver.solve(q_new, {}, fixed, max_iterations=5, avoid=False).q
            R = self.rows_at(q_new, *key, R=cur)
        return q_new, self.report(R, rows, active, halvings, changed)
