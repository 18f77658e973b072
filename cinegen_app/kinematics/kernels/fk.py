"""Compiled forward kinematics and node Jacobians over `RobotArrays` (mimic joints folded in)."""

from __future__ import annotations

import math

from .layout import JOINT_FIXED, JOINT_REVOLUTE, kernel


@kernel
def fk(rb, q, T):
    """Poses of all nodes (3x4 affine, base frame) into T[N,3,4]."""
    parent, C, jtype, qidx = rb.parent, rb.C, rb.jtype, rb.qidx
    N = parent.shape[0]
    for a in range(3):
        for b in range(4):
            T[0, a, b] = 1.0 if a == b else 0.0
    for i in range(1, N):
        p = parent[i]
        jt = jtype[i]
        if jt == JOINT_FIXED:
            for a in range(3):
                t0 = T[p, a, 0]
                t1 = T[p, a, 1]
                t2 = T[p, a, 2]
                for b in range(4):
                    T[i, a, b] = t0 * C[i, 0, b] + t1 * C[i, 1, b] + t2 * C[i, 2, b]
                T[i, a, 3] += T[p, a, 3]
            continue
        value = rb.qmul[i] * q[qidx[i]] + rb.qoff[i]
        th = rb.th0[i]
        r = rb.r0[i]
        if jt == JOINT_REVOLUTE:
            th = value
        else:
            r = value
        c = math.cos(th)
        s = math.sin(th)
        # T[i] = (T[p] C) Rz(theta) Tz(r), one row of T[p] C at a time
        for a in range(3):
            t0 = T[p, a, 0]
            t1 = T[p, a, 1]
            t2 = T[p, a, 2]
            x0 = t0 * C[i, 0, 0] + t1 * C[i, 1, 0] + t2 * C[i, 2, 0]
            x1 = t0 * C[i, 0, 1] + t1 * C[i, 1, 1] + t2 * C[i, 2, 1]
            x2 = t0 * C[i, 0, 2] + t1 * C[i, 1, 2] + t2 * C[i, 2, 2]
            x3 = t0 * C[i, 0, 3] + t1 * C[i, 1, 3] + t2 * C[i, 2, 3]
            T[i, a, 0] = c * x0 + s * x1
            T[i, a, 1] = c * x1 - s * x0
            T[i, a, 2] = x2
            T[i, a, 3] = r * x2 + x3 + T[p, a, 3]


@kernel
def node_jacobian(rb, T, k, J):
    """J[6,n] of node index k: rows [linear velocity of the origin; angular velocity], base frame.
    A mimic joint adds its column, times its multiplier, to its master's column."""
    parent, jtype, qidx, qmul = rb.parent, rb.jtype, rb.qidx, rb.qmul
    J[:, :] = 0.0
    px = T[k, 0, 3]
    py = T[k, 1, 3]
    pz = T[k, 2, 3]
    i = k
    while i > 0:
        col = qidx[i]
        if col >= 0:
            m = qmul[i]
            zx = T[i, 0, 2] * m
            zy = T[i, 1, 2] * m
            zz = T[i, 2, 2] * m
            if jtype[i] == JOINT_REVOLUTE:
                dx = px - T[i, 0, 3]
                dy = py - T[i, 1, 3]
                dz = pz - T[i, 2, 3]
                J[0, col] += zy * dz - zz * dy
                J[1, col] += zz * dx - zx * dz
                J[2, col] += zx * dy - zy * dx
                J[3, col] += zx
                J[4, col] += zy
                J[5, col] += zz
            else:
                J[0, col] += zx
                J[1, col] += zy
                J[2, col] += zz
        i = parent[i]


@kernel
def sync_mimic(rb, q):
    """Set every mimic column of q from its master: q[c] = mimic_mul[c] * q[master] + mimic_off[c]."""
    for c in range(q.shape[0]):
        m = rb.mimic_of[c]
        if m >= 0:
            q[c] = rb.mimic_mul[c] * q[m] + rb.mimic_off[c]
