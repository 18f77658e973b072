"""Collision inequality rows: distances of the checked pairs, their Jacobians, velocity dampers.

For each pair (shape a on node A, shape b on node B or an obstacle) closer than the influence
distance d_i, with d its surface distance, p_a, p_b the witness points and n the unit normal
from b to a (`distance.py`):

    J_d = n^T (J_p(A, p_a) - J_p(B, p_b))        (J_p(B, .) = 0 for an obstacle)
    J_d dq >= -xi (d - d_s) / (d_i - d_s)         (velocity damper, per step)

J_p(X, p) is the translational Jacobian of the point p moving with node X: J_v + omega x r with
r = p - origin(X) (equivalently z_j x (p - o_j) per revolute joint j on X's path, z_j per
prismatic joint). xi (m per step) is the largest approach allowed per step at d = d_i; with
xi <= d_i - d_s the distance can approach d_s only exponentially, never cross it to first
order, whatever d is; below d_s the bound turns positive and pushes the pair apart. A pair
farther than d_i can still reach the margin in one step when a step moves a point by more than
d_i - d_s (a 0.1 rad step swings a point 0.8 m away by 8 cm): rows are therefore made for every
pair closer than a cutoff d_cutoff >= d_i (the same damper formula, which only constrains the
pairs a step could bring close), up to every pair (d_cutoff = inf). The damper follows
Faverjon & Tournassoud, "A local based approach for path planning of manipulators with a high
number of degrees of freedom", ICRA 1987, and its use as an inequality task in a task-priority
solver in Kanoun, Lamiraux & Wieber, "Kinematic control of redundant manipulators: generalizing
the task-priority framework to inequality tasks", IEEE T-RO 27(4), 2011.

`collision_rows` is the compiled kernel (callable from the solver's step kernel);
`collision_rows_reference` the numpy version on the public `Kinematics` API; `evaluate` a
Python convenience returning everything for display.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from . import reference
from .bundle import CollisionArrays
from .distance import segment_box, segment_segment

#: Defaults (m; xi in m per step): influence distance, safety margin, damper gain.
DEFAULT_INFLUENCE = 0.05
DEFAULT_SAFETY = 0.01
DEFAULT_XI = 0.02

__all__ = ["DEFAULT_INFLUENCE", "DEFAULT_SAFETY", "DEFAULT_XI", "world_segments", "pair_distance",
           "add_point_row", "collision_rows",
           "collision_rows_reference", "distances_reference", "evaluate", "RowsResult", "check_parameters"]


@njit(cache=True, inline="always")  # compiled into its one caller
def world_segments(T, snode, sp, W):
    """W[S,2,3]: every shape's segment ends in the base frame (T: node poses (N,3,4))."""
    for s in range(snode.shape[0]):
        k = snode[s]
        for e in range(2):
            for a in range(3):
                W[s, e, a] = (T[k, a, 0] * sp[s, e, 0] + T[k, a, 1] * sp[s, e, 1]
                              + T[k, a, 2] * sp[s, e, 2] + T[k, a, 3])


@njit(cache=True, inline="always")  # compiled into its one caller
def pair_distance(W, srad, okind, opose, osize, pa, pb, ptype, k, out):
    """Signed surface distance of pair k; out[9] = witness a, witness b, normal b -> a."""
    i = pa[k]
    if ptype[k] == 0:
        j = pb[k]
        return segment_segment(W[i, 0], W[i, 1], srad[i], W[j, 0], W[j, 1], srad[j], out)
    o = pb[k]
    if okind[o] == 0:
        return segment_box(W[i, 0], W[i, 1], srad[i], opose[o], osize[o], out)
    h = 0.0
    r = osize[o, 0]
    if okind[o] == 2:
        h = osize[o, 0]
        r = osize[o, 1]
    e = out[0:6]  # scratch: segment_segment reads its ends before writing out
    for a in range(3):
        e[a] = opose[o, a, 3] - h * opose[o, a, 2]
        e[3 + a] = opose[o, a, 3] + h * opose[o, a, 2]
    return segment_segment(W[i, 0], W[i, 1], srad[i], e[0:3], e[3:6], r, out)


@njit(cache=True, inline="always")  # compiled into its one caller
def _bound_gap(W, srad, opose, osize, okind, i, j, kind):
    """A lower bound of a pair's distance: the gap between bounding spheres (segment middle,
    half length + radius; a box's half diagonal)."""
    cx = 0.5 * (W[i, 0, 0] + W[i, 1, 0])
    cy = 0.5 * (W[i, 0, 1] + W[i, 1, 1])
    cz = 0.5 * (W[i, 0, 2] + W[i, 1, 2])
    hx = 0.5 * (W[i, 1, 0] - W[i, 0, 0])
    hy = 0.5 * (W[i, 1, 1] - W[i, 0, 1])
    hz = 0.5 * (W[i, 1, 2] - W[i, 0, 2])
    ra = math.sqrt(hx * hx + hy * hy + hz * hz) + srad[i]
    if kind == 0:
        dx = cx - 0.5 * (W[j, 0, 0] + W[j, 1, 0])
        dy = cy - 0.5 * (W[j, 0, 1] + W[j, 1, 1])
        dz = cz - 0.5 * (W[j, 0, 2] + W[j, 1, 2])
        gx = 0.5 * (W[j, 1, 0] - W[j, 0, 0])
        gy = 0.5 * (W[j, 1, 1] - W[j, 0, 1])
        gz = 0.5 * (W[j, 1, 2] - W[j, 0, 2])
        rb = math.sqrt(gx * gx + gy * gy + gz * gz) + srad[j]
    else:
        dx = cx - opose[j, 0, 3]
        dy = cy - opose[j, 1, 3]
        dz = cz - opose[j, 2, 3]
        if okind[j] == 0:
            rb = math.sqrt(osize[j, 0] ** 2 + osize[j, 1] ** 2 + osize[j, 2] ** 2)
        elif okind[j] == 1:
            rb = osize[j, 0]
        else:
            rb = osize[j, 0] + osize[j, 1]
    return math.sqrt(dx * dx + dy * dy + dz * dz) - ra - rb


@njit(cache=True)
def add_point_row(T, parent, jtype, qidx, k, px, py, pz, nx, ny, nz, sign, row):
    """row += sign * n^T J_p(node index k, point p): the point Jacobian projected on n."""
    i = k
    while i > 0:
        col = qidx[i]
        if col >= 0:
            zx = T[i, 0, 2]
            zy = T[i, 1, 2]
            zz = T[i, 2, 2]
            if jtype[i] == 1:
                dx = px - T[i, 0, 3]
                dy = py - T[i, 1, 3]
                dz = pz - T[i, 2, 3]
                # n . (z x d)
                row[col] += sign * (nx * (zy * dz - zz * dy) + ny * (zz * dx - zx * dz)
                                    + nz * (zx * dy - zy * dx))
            else:
                row[col] += sign * (nx * zx + ny * zy + nz * zz)
        i = parent[i]


@njit(cache=True)
def collision_rows(T, parent, jtype, qidx, snode, sp, srad, okind, opose, osize, pa, pb, ptype,
                   d_influence, d_safety, xi, d_cutoff, A, b, dist, wit, active):
    """Rows of every pair closer than d_cutoff (>= d_influence; the damper's slope is set by
    d_influence), packed at the top of A[P,n], b[P].

    dist[P] gets every pair's distance: exact below d_cutoff; for a pair whose bounding spheres
    are farther apart than d_cutoff, that gap (a lower bound >= d_cutoff, witnesses zeroed).
    wit[P,9] the witnesses, active[:m] the pair index of each row. Returns m, the row count."""
    S = snode.shape[0]
    W = np.empty((S, 2, 3))
    world_segments(T, snode, sp, W)
    n = A.shape[1]
    m = 0
    span = d_influence - d_safety
    for k in range(pa.shape[0]):
        w = wit[k]
        lower = _bound_gap(W, srad, opose, osize, okind, pa[k], pb[k], ptype[k])
        if lower >= d_cutoff:  # bounding spheres farther apart than the cutoff: no exact distance
            dist[k] = lower
            for a in range(9):
                w[a] = 0.0
            continue
        d = pair_distance(W, srad, okind, opose, osize, pa, pb, ptype, k, w)
        dist[k] = d
        if d < d_cutoff:
            for j in range(n):
                A[m, j] = 0.0
            add_point_row(T, parent, jtype, qidx, snode[pa[k]], w[0], w[1], w[2], w[6], w[7], w[8],
                          1.0, A[m])
            if ptype[k] == 0:
                add_point_row(T, parent, jtype, qidx, snode[pb[k]], w[3], w[4], w[5], w[6], w[7],
                              w[8], -1.0, A[m])
            b[m] = -xi * (d - d_safety) / span
            active[m] = k
            m += 1
    return m


def check_parameters(d_influence: float, d_safety: float, xi: float) -> None:
    """ValueError unless 0 <= d_safety < d_influence and 0 < xi <= d_influence - d_safety."""
    if not (0.0 <= d_safety < d_influence):
        raise ValueError(f"collision margins: need 0 <= safety margin ({d_safety * 1000:g} mm) < "
                         f"influence distance ({d_influence * 1000:g} mm)")
    if not (0.0 < xi <= d_influence - d_safety + 1e-15):
        raise ValueError(f"collision damper gain xi = {xi * 1000:g} mm/step must be in (0, "
                         f"influence - margin = {(d_influence - d_safety) * 1000:g} mm]")


class RowsResult(NamedTuple):
    A: np.ndarray  # (m, n) distance Jacobian rows
    b: np.ndarray  # (m,) lower bounds of A dq (m per step)
    active: np.ndarray  # (m,) pair index of each row
    dist: np.ndarray  # (P,) every pair's surface distance, m
    witness: np.ndarray  # (P, 9) witness a, witness b, normal b -> a (base frame)

    def closest(self) -> int:
        """Index of the closest pair (-1 without pairs)."""
        return int(np.argmin(self.dist)) if self.dist.size else -1


def evaluate(kin, arrays: CollisionArrays, q, d_influence: float, d_safety: float,
             xi: float, d_cutoff: float | None = None) -> RowsResult:
    """The compiled rows at q (FK through `kin.forward_array`); rows for the pairs closer than
    d_cutoff (default d_influence; inf: every pair)."""
    check_parameters(d_influence, d_safety, xi)
    d_cutoff = d_influence if d_cutoff is None else max(float(d_cutoff), d_influence)
    T = np.ascontiguousarray(kin.forward_array(q)[:, :3, :])
    P = arrays.n_pairs
    A = np.zeros((P, kin.n))
    b = np.zeros(P)
    dist = np.zeros(P)
    wit = np.zeros((P, 9))
    active = np.zeros(P, dtype=np.int64)
    m = collision_rows(T, kin.arrays.parent, kin.arrays.jtype, kin.arrays.qidx, arrays.snode, arrays.sp, arrays.srad,
                       arrays.okind, arrays.opose, arrays.osize, arrays.pa, arrays.pb, arrays.ptype,
                       d_influence, d_safety, xi, d_cutoff, A, b, dist, wit, active)
    return RowsResult(A[:m], b[:m], active[:m], dist, wit)


def _point_jacobian(kin, q, node, p, poses):
    """J_v + omega x r of point p moving with node (public Kinematics API)."""
    J = kin.jacobian(q, node)
    r = np.asarray(p) - poses[node][:3, 3]
    return J[:3] + np.cross(J[3:].T, r).T


def distances_reference(kin, q, arrays: CollisionArrays):
    """(dist (P,), witnesses (P, 9)) of every pair at q, numpy (`reference.py`, `kin.forward`):
    the capsule pairs in one vectorised call, the pairs with one obstacle in another."""
    poses = kin.forward(q)
    nodes = kin.nodes
    W = np.array([[poses[nodes[k]][:3, :3] @ e + poses[nodes[k]][:3, 3] for e in arrays.sp[s]]
                  for s, k in enumerate(arrays.snode)]).reshape(-1, 2, 3)
    P = arrays.n_pairs
    dist = np.zeros(P)
    wit = np.zeros((P, 9))
    pa, pb, ptype = (np.asarray(x)[:P] for x in (arrays.pa, arrays.pb, arrays.ptype))

    def put(ks, res) -> None:
        d, wa, wb, n = (np.asarray(x, dtype=float) for x in res)
        dist[ks] = d
        wit[ks] = np.concatenate([wa, wb, n], axis=-1)

    groups = [(np.flatnonzero(ptype == 0), None)]
    groups += [(np.flatnonzero((ptype != 0) & (pb == o)), o) for o in np.unique(pb[ptype != 0])]
    for ks, o in groups:
        if not ks.size:
            continue
        i = pa[ks]
        a0, a1, ra = W[i, 0], W[i, 1], arrays.srad[i]
        if o is None:
            j = pb[ks]
            put(ks, reference.segment_segment(a0, a1, ra, W[j, 0], W[j, 1], arrays.srad[j]))
        elif arrays.okind[o] == 0:
            put(ks, reference.segment_box(a0, a1, ra, arrays.opose[o], arrays.osize[o]))
        else:
            h, r = (0.0, arrays.osize[o, 0]) if arrays.okind[o] == 1 else arrays.osize[o, :2]
            c, z = arrays.opose[o, :, 3], arrays.opose[o, :, 2]
            ends = np.broadcast_to(c - h * z, a0.shape), np.broadcast_to(c + h * z, a0.shape)
            put(ks, reference.segment_segment(a0, a1, ra, *ends, np.full(ks.size, r)))
    return dist, wit


def collision_rows_reference(kin, q, arrays: CollisionArrays, d_influence: float, d_safety: float,
                             xi: float, d_cutoff: float | None = None) -> RowsResult:
    """numpy reference of `collision_rows`: kin.forward / kin.jacobian and `reference.py`."""
    check_parameters(d_influence, d_safety, xi)
    d_cutoff = d_influence if d_cutoff is None else max(float(d_cutoff), d_influence)
    poses = kin.forward(q)
    nodes = kin.nodes
    dist, wit = distances_reference(kin, q, arrays)
    rows, bs, act = [], [], []
    for k in range(arrays.n_pairs):
        if dist[k] < d_cutoff:
            wa, wb, n = wit[k, :3], wit[k, 3:6], wit[k, 6:]
            row = n @ _point_jacobian(kin, q, nodes[arrays.snode[arrays.pa[k]]], wa, poses)
            if arrays.ptype[k] == 0:
                row = row - n @ _point_jacobian(kin, q, nodes[arrays.snode[arrays.pb[k]]], wb, poses)
            rows.append(row)
            bs.append(-xi * (dist[k] - d_safety) / (d_influence - d_safety))
            act.append(k)
    A = np.array(rows).reshape(-1, kin.n)
    return RowsResult(A, np.array(bs), np.array(act, dtype=np.int64), dist, wit)
