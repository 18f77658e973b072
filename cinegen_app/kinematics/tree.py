"""Kinematics: a `Robot` compiled into tree-ordered flat arrays, forward kinematics and Jacobians.

    kin = Kinematics(robot)
    kin.joints            # ids of the movable links, the order of q
    kin.limits            # (n, 2), +-inf where unlimited (a master's include its mimics')
    kin.home()            # q from the file's theta / r, loops closed (KinematicsError if they can't)
    kin.forward(q)        # {node id: 4x4 base_T_node}, 0 is the base
    kin.jacobian(q, node) # (6, n) [linear velocity of the node origin; angular velocity], base frame

    kin.joint_names       # joint names in q order; kin.node_id("name") -> node id
    kin.arrays            # the RobotArrays bundle the compiled kernels take

`forward` / `jacobian` use the compiled kernels (`kernels/`); `forward_reference` /
`jacobian_reference` are the readable numpy versions the tests compare against;
`forward_batch` evaluates many configurations at once (vectorised numpy).

Mimic joints (`Link.mimic`: joint = multiplier * master + offset) keep their column in q, but
it is not a free variable: forward kinematics reads the master's value, the mimic's Jacobian
column is folded into the master's (and is zero), the solver never moves it on its own, and
the master's limits shrink so the mimic's limits hold too.
"""

from __future__ import annotations

import math

import numpy as np

from ..model import Frame, Link, Robot
from . import kernels
from .kernels.layout import JOINT_CODES, RobotArrays
from .transforms import kk_transform

__all__ = ["Kinematics", "KinematicsError"]

class KinematicsError(ValueError):
    """A robot cannot be compiled or assembled (bad tree, loop that cannot close...)."""


class Kinematics:
    """Forward kinematics and Jacobians of one robot (tree with cut loops)."""

    def __init__(self, robot: Robot):
        self.robot = robot
        self.name = robot.name
        nodes_by_id: dict[int, Link | Frame] = {}
        for table in (robot.links, robot.frames):
            for nid, node in table.items():
                if nid == 0 or nid in nodes_by_id:
                    raise KinematicsError(f"robot {robot.name!r}: node id {nid} is used twice (0 is the base)")
                nodes_by_id[nid] = node
        children: dict[int, list[int]] = {}
        for nid, node in nodes_by_id.items():
            if node.pred != 0 and node.pred not in nodes_by_id:
                raise KinematicsError(f"robot {robot.name!r}: node {nid} has unknown antecedent {node.pred}")
            children.setdefault(node.pred, []).append(nid)
        # depth-first from the base, children by id: a stable tree order
        order = [0]
        stack = sorted(children.get(0, []), reverse=True)
        while stack:
            nid = stack.pop()
            order.append(nid)
            stack.extend(sorted(children.get(nid, []), reverse=True))
        if len(order) != len(nodes_by_id) + 1:
            missing = sorted(set(nodes_by_id) - set(order))
            raise KinematicsError(f"robot {robot.name!r}: nodes {missing} are not connected to the base (cycle)")
        self.nodes: list[int] = order
        self.index: dict[int, int] = {nid: i for i, nid in enumerate(order)}
        self.joints: list[int] = [nid for nid in order[1:] if nodes_by_id[nid].joint != "fixed"]
        self.joint_index: dict[int, int] = {j: c for c, j in enumerate(self.joints)}
        self.actuated: list[int] = [j for j in self.joints if nodes_by_id[j].actuated]
        n = len(self.joints)
        self.n = n

        N = len(order)
        parent = np.full(N, -1, dtype=np.int64)
        C = np.zeros((N, 3, 4))
        C[0, :3, :3] = np.eye(3)
        jtype = np.zeros(N, dtype=np.int64)
        qidx = np.full(N, -1, dtype=np.int64)
        th0 = np.zeros(N)
        r0 = np.zeros(N)
        self._nodes_by_id = nodes_by_id
        lo = np.full(n, -np.inf)
        hi = np.full(n, np.inf)
        q_file = np.zeros(n)
        revolute = np.zeros(n, dtype=np.bool_)
        for i, nid in enumerate(order[1:], start=1):
            node = nodes_by_id[nid]
            kind = node.joint
            if kind not in JOINT_CODES:
                raise KinematicsError(f"robot {robot.name!r}: node {nid} has unknown joint kind {kind!r}")
            parent[i] = self.index[node.pred]
            jtype[i] = JOINT_CODES[kind]
            pars = (node.gamma, node.epsilon, node.alpha, node.d, node.theta, node.r)
            if not np.isfinite(pars).all():
                raise KinematicsError(f"robot {robot.name!r}: node {nid} has a non-finite parameter")
            if kind == "fixed":
                full = kk_transform(*pars)
            else:
                full = kk_transform(node.gamma, node.epsilon, node.alpha, node.d, 0.0, 0.0)
                c = self.joint_index[nid]
                qidx[i] = c
                q_file[c] = node.theta if kind == "revolute" else node.r
                revolute[c] = kind == "revolute"
                if node.limits is not None:
                    a, b = float(node.limits[0]), float(node.limits[1])
                    if not a <= b:
                        raise KinematicsError(f"robot {robot.name!r}: joint {nid} has limits {node.limits} (min > max)")
                    lo[c], hi[c] = a, b
            C[i] = full[:3]
            th0[i] = node.theta
            r0[i] = node.r
        qmul = np.ones(N)
        qoff = np.zeros(N)
        mimic_of = np.full(n, -1, dtype=np.int64)
        mimic_mul = np.ones(n)
        mimic_off = np.zeros(n)
        #: mimic joint id -> (master joint id, multiplier, offset), chains resolved to a free master
        self.mimic: dict[int, tuple[int, float, float]] = {}
        for j in self.joints:
            if nodes_by_id[j].mimic is None:
                continue
            master, mul, off = self._resolve_mimic(j)
            c, cm = self.joint_index[j], self.joint_index[master]
            self.mimic[j] = (master, mul, off)
            mimic_of[c], mimic_mul[c], mimic_off[c] = cm, mul, off
            i = self.index[j]
            qidx[i], qmul[i], qoff[i] = cm, mul, off
        for j, (master, mul, off) in self.mimic.items():  # the mimic's limits, through its master
            c, cm = self.joint_index[j], self.joint_index[master]
            if mul != 0.0:
                a, b = sorted(((lo[c] - off) / mul, (hi[c] - off) / mul))
                lo[cm], hi[cm] = max(lo[cm], a), min(hi[cm], b)
                if lo[cm] > hi[cm]:
                    raise KinematicsError(f"robot {robot.name!r}: joint {master}'s limits and those of its "
                                          f"mimic joint {j} leave no common range")
        for j, (master, mul, off) in self.mimic.items():
            q_file[self.joint_index[j]] = mul * q_file[self.joint_index[master]] + off
        self.limits = np.column_stack([lo, hi]) if n else np.zeros((0, 2))
        self.revolute = revolute.copy()  # per column: True revolute, False prismatic
        #: per column: True when the column is a mimic joint (follows its master, not free)
        self.mimic_columns = mimic_of >= 0
        self.q_file = q_file
        self.arrays = RobotArrays(parent, C, jtype, qidx, qmul, qoff, th0, r0, lo, hi, revolute,
                                  mimic_of, mimic_mul, mimic_off)
        self.joint_names: list[str] = [nodes_by_id[j].joint_name for j in self.joints]
        self._node_ids: dict[str, int] = {}
        if robot.base.name:
            self._node_ids[robot.base.name] = 0
        for nid, node in nodes_by_id.items():
            name = node.node_name if isinstance(node, Link) else node.name
            if name:
                if name in self._node_ids:
                    raise KinematicsError(f"robot {robot.name!r}: node name {name!r} is used by nodes "
                                          f"{self._node_ids[name]} and {nid}")
                self._node_ids[name] = nid
        for lp in robot.loops:
            for nid in (lp.a, lp.b):
                if nid not in self.index:
                    raise KinematicsError(f"robot {robot.name!r}: loop {lp.a}-{lp.b} names unknown node {nid}")
            if lp.kind not in ("rigid", "revolute", "spherical"):
                raise KinematicsError(f"robot {robot.name!r}: loop {lp.a}-{lp.b} has unknown kind {lp.kind!r}")
        self.loops = list(robot.loops)
        self._home: np.ndarray | None = None

    def _resolve_mimic(self, j: int) -> tuple[int, float, float]:
        """(free master joint id, multiplier, offset) of mimic joint j, following chains."""
        mul, off, cur, seen = 1.0, 0.0, j, [j]
        while True:
            node = self._nodes_by_id[cur]
            mm = getattr(node, "mimic", None)
            if mm is None:
                return cur, mul, off
            m = mm.master
            if m not in self.joint_index:
                raise KinematicsError(f"robot {self.name!r}: joint {cur} mimics {m!r}, which is not a movable "
                                      f"joint (joints: {self.joints})")
            if m in seen:
                raise KinematicsError(f"robot {self.name!r}: mimic joints {seen} follow each other in a loop")
            mul, off = mul * float(mm.multiplier), mul * float(mm.offset) + off
            if not (math.isfinite(mul) and math.isfinite(off)):
                raise KinematicsError(f"robot {self.name!r}: joint {cur} has a non-finite mimic multiplier or offset")
            seen.append(m)
            cur = m

    def node_id(self, name: str) -> int:
        """The node id of a node name (Base / Frame `name`, Link `node_name`); KeyError if unknown."""
        try:
            return self._node_ids[name]
        except KeyError:
            raise KeyError(f"robot {self.name!r} has no node named {name!r} "
                           f"(names: {sorted(self._node_ids)})") from None

    # ---------------------------------------------------------------- configuration
    def _check_q(self, q) -> np.ndarray:
        q = np.ascontiguousarray(q, dtype=float)
        if q.shape != (self.n,):
            raise ValueError(f"q must have shape ({self.n},) for robot {self.name!r}, not {q.shape}")
        if not np.isfinite(q).all():
            raise ValueError("q contains NaN or inf")
        return q

    def clip(self, q) -> np.ndarray:
        """q clipped into the joint limits, mimic joints set from their masters."""
        out = np.clip(np.asarray(q, dtype=float), self.arrays.lo, self.arrays.hi)
        for j, (master, mul, off) in self.mimic.items():
            out[..., self.joint_index[j]] = mul * out[..., self.joint_index[master]] + off
        return out

    def home(self) -> np.ndarray:
        """The file's theta / r values, with loops closed (nearest closed configuration).

        With loops open, the loops are solved from the file's values by minimum-norm damped
        Newton steps, first holding the actuated joints at their file values, then (if that
        fails) moving every joint. Raises KinematicsError naming the worst loop and its
        residual in mm when the mechanism cannot close.
        """
        if self._home is not None:
            return self._home.copy()
        q = self.clip(self.q_file)
        if self.loops:
            from .solver import Solver
            solver = Solver(self)
            if self.loop_error(q) > solver.options.loop_tolerance:
                attempts = []
                if self.actuated:
                    attempts.append({j: q[self.joint_index[j]] for j in self.actuated})
                attempts.append({})
                res = None
                for locked in attempts:
                    res = solver.solve(q, targets={}, locked=locked, secondary=False)
                    if res.status == "converged":
                        break
                if res is None or res.status != "converged":
                    worst, pos, rot = self.worst_loop(res.q)
                    raise KinematicsError(
                        f"robot {self.name!r}: loop {worst.a}-{worst.b} ({worst.kind}) cannot close: "
                        f"residual {pos * 1000:.3f} mm, {np.degrees(rot):.3f} deg after {res.iterations} "
                        f"iterations ({res.status})")
                q = res.q
        self._home = q.copy()
        return q

    # ---------------------------------------------------------------- forward kinematics
    def forward_array(self, q) -> np.ndarray:
        """Poses of all nodes, (N, 4, 4) in tree order (`self.nodes`)."""
        q = self._check_q(q)
        T = np.empty((len(self.nodes), 3, 4))  # per call: forward() may run in several threads
        kernels.run(kernels.fk, self.arrays, q, T)
        out = np.zeros((len(self.nodes), 4, 4))
        out[:, :3, :] = T
        out[:, 3, 3] = 1.0
        return out

    def forward(self, q) -> dict[int, np.ndarray]:
        """{node id: 4x4 base_T_node} for every node, the base (0) included."""
        arr = self.forward_array(q)
        return {nid: arr[i] for i, nid in enumerate(self.nodes)}

    def _reference_value(self, q, nid: int) -> float:
        """Joint value of movable node nid from the model: its q entry, or multiplier * master +
        offset for a mimic joint (readable reference; the kernels use RobotArrays.qmul / qoff)."""
        node = self._nodes_by_id[nid]
        mm = getattr(node, "mimic", None)
        if mm is None:
            return float(q[self.joint_index[nid]])
        return mm.multiplier * self._reference_value(q, mm.master) + mm.offset

    def forward_reference(self, q) -> dict[int, np.ndarray]:
        """Readable numpy FK from the model: the product of Kleinfinger transforms down the tree."""
        q = self._check_q(q)
        poses = {0: np.eye(4)}
        for nid in self.nodes[1:]:
            node = self._nodes_by_id[nid]
            th, r = node.theta, node.r
            if node.joint == "revolute":
                th = self._reference_value(q, nid)
            elif node.joint == "prismatic":
                r = self._reference_value(q, nid)
            poses[nid] = poses[node.pred] @ kk_transform(node.gamma, node.epsilon, node.alpha, node.d, th, r)
        return poses

    def forward_batch(self, Q) -> np.ndarray:
        """Vectorised FK of B configurations: (B, n) -> (B, N, 4, 4) in tree order (numpy).

        Computed in a (N, 4, 4, B) layout so every operation runs on contiguous length-B
        vectors; per node: base_T_pred @ C (the constant part), then the joint's Rz(theta) Tz(r)
        in closed form on the columns. The result is a transposed view of that array.
        """
        Q = np.asarray(Q, dtype=float)
        if Q.ndim != 2 or Q.shape[1] != self.n:
            raise ValueError(f"Q must have shape (B, {self.n})")
        B = Q.shape[0]
        N = len(self.nodes)
        QT = np.ascontiguousarray(Q.T)
        out = np.zeros((N, 4, 4, B))
        out[:, 3, 3] = 1.0
        for a in range(3):
            out[0, a, a] = 1.0
        M = np.empty((3, 4, B))
        ra = self.arrays
        for i in range(1, N):
            P = out[ra.parent[i]]
            C = ra.C[i]
            for a in range(3):
                for b in range(4):
                    np.multiply(P[a, 0], C[0, b], out=M[a, b])
                    M[a, b] += P[a, 1] * C[1, b]
                    M[a, b] += P[a, 2] * C[2, b]
                M[a, 3] += P[a, 3]
            dst = out[i]
            jt = ra.jtype[i]
            if jt == 0:
                dst[:3] = M
                continue
            value = ra.qmul[i] * QT[ra.qidx[i]] + ra.qoff[i]
            if jt == 1:
                th = value
                r = ra.r0[i]
            else:
                th = np.full(B, ra.th0[i])
                r = value
            ct, st = np.cos(th), np.sin(th)
            for a in range(3):
                np.multiply(ct, M[a, 0], out=dst[a, 0])
                dst[a, 0] += st * M[a, 1]
                np.multiply(ct, M[a, 1], out=dst[a, 1])
                dst[a, 1] -= st * M[a, 0]
                dst[a, 2] = M[a, 2]
                np.multiply(r, M[a, 2], out=dst[a, 3])
                dst[a, 3] += M[a, 3]
        return out.transpose(3, 0, 1, 2)

    # ---------------------------------------------------------------- Jacobians
    def jacobian(self, q, node: int) -> np.ndarray:
        """(6, n): [linear velocity of the node origin; angular velocity] per unit joint rate, base frame."""
        q = self._check_q(q)
        if node not in self.index:
            raise ValueError(f"unknown node {node!r}")
        T = np.empty((len(self.nodes), 3, 4))
        kernels.run(kernels.fk, self.arrays, q, T)
        J = np.zeros((6, self.n))
        kernels.run(kernels.node_jacobian, self.arrays, T, self.index[node], J)
        return J

    def jacobian_reference(self, q, node: int) -> np.ndarray:
        """Readable numpy Jacobian from the model: one column per joint on the path from the base to
        the node; a mimic joint's column, times its multiplier, is added to its master's."""
        poses = self.forward_reference(q)
        J = np.zeros((6, self.n))
        p = poses[node][:3, 3]
        nid = node
        while nid != 0:
            link = self._nodes_by_id[nid]
            if link.joint != "fixed":
                X = poses[nid]
                z = X[:3, 2]
                col = np.concatenate([np.cross(z, p - X[:3, 3]), z]) if link.joint == "revolute" \
                    else np.concatenate([z, np.zeros(3)])
                j, mul = nid, 1.0
                while getattr(self._nodes_by_id[j], "mimic", None) is not None:
                    mm = self._nodes_by_id[j].mimic
                    j, mul = mm.master, mul * mm.multiplier
                J[:, self.joint_index[j]] += mul * col
            nid = link.pred
        return J

    def path(self, node: int) -> list[int]:
        """Joint ids that move `node` (from the base outwards)."""
        out = []
        nid = node
        while nid != 0:
            link = self._nodes_by_id[nid]
            if link.joint != "fixed":
                out.append(nid)
            nid = link.pred
        return out[::-1]

    # ---------------------------------------------------------------- loops
    def loop_errors(self, q) -> list[tuple[float, float]]:
        """Per loop: (position error m, rotation error rad)."""
        from .constraints import LoopClosure
        return [LoopClosure(lp.a, lp.b, lp.kind).errors(self, q) for lp in self.loops]

    def loop_error(self, q) -> float:
        """Worst loop error (m or rad), 0 without loops."""
        errs = self.loop_errors(q)
        return max((max(e) for e in errs), default=0.0)

    def worst_loop(self, q):
        """(loop, position error m, rotation error rad) of the loop furthest from closing."""
        errs = self.loop_errors(q)
        i = int(np.argmax([max(e) for e in errs]))
        return self.loops[i], errs[i][0], errs[i][1]

    def __repr__(self) -> str:
        return f"Kinematics({self.name!r}, nodes={len(self.nodes)}, joints={self.n}, loops={len(self.loops)})"
