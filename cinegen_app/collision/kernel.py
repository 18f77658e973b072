"""The compiled avoiding step: collision rows at q0, the projection of the solver's step, the second-order check, in one call.

    m = avoid_kernel(rb, q0, q_step, dq, free, lo, hi, Bn, nb, snode, sp, srad, okind, opose, osize, pa, pb, ptype,
                     d_influence, d_safety, xi, d_cutoff, max_halvings, have_rows,
                     T, A, b, dist, wit, active, old, out, q_new, info)

What `avoid.CollisionModel.avoid` does in Python for closed-loop and mimic robots, compiled
for the others (one kernel call instead of a dozen small numpy operations per tick):
forward kinematics (`kinematics.kernels.fk`) and `rows.collision_rows` at q0 (skipped when
have_rows: the buffers already hold q0's rows, computed by the previous call's check at its
q_new), `projection.project_step` of dq = (q_step - q0) x free (the solver's plain step; free joints, the limits lo/hi as absolute bounds),
then q_new = clip(q0 + out), its rows, halving out while a pair ends more than 0.1 mm
inside its margin and closer than at q0; after max_halvings q_new = q0. The buffers then hold q_new's
rows. info[0] rows at q0, [1] projection status, [2] halvings, [3] 1.0 when the rows changed
the step, [4] the closest pair at q_new (-1: no pair).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..kinematics.kernels.fk import fk
from .projection import project_step
from .rows import collision_rows

__all__ = ["avoid_kernel"]


@njit(cache=True)
def avoid_kernel(rb, q0, q_step, dq, free, lo, hi, Bn, nb, snode, sp, srad, okind, opose, osize, pa, pb, ptype,
                 d_influence, d_safety, xi, d_cutoff, max_halvings, have_rows,
                 T, A, b, dist, wit, active, old, out, q_new, info):
    n = q0.shape[0]
    P = pa.shape[0]
    for j in range(n):  # the plain step, free joints only
        dq[j] = (q_step[j] - q0[j]) * free[j]
    if not have_rows:
        fk(rb, q0, T)
    m = 0
    if have_rows:
        m = int(info[5])
    else:
        m = collision_rows(T, rb.parent, rb.jtype, rb.qidx, snode, sp, srad, okind, opose, osize, pa, pb,
                           ptype, d_influence, d_safety, xi, d_cutoff, A, b, dist, wit, active)
    status = 0
    if m > 0:
        dlo = np.empty(n)
        dhi = np.empty(n)
        for j in range(n):
            dlo[j] = lo[j] - q0[j]
            dhi[j] = hi[j] - q0[j]
        status = project_step(A, b, m, dq, Bn, nb, free, dlo, dhi, out)
    else:
        for j in range(n):
            out[j] = dq[j]
    changed = 0.0
    for j in range(n):
        if out[j] != dq[j]:
            changed = 1.0
    for k in range(P):
        old[k] = min(dist[k], d_safety - 1e-4)
    halvings = 0
    m_new = 0
    while True:
        for j in range(n):
            x = q0[j] + out[j]
            if x < lo[j]:
                x = lo[j]
            if x > hi[j]:
                x = hi[j]
            q_new[j] = x
        fk(rb, q_new, T)
        m_new = collision_rows(T, rb.parent, rb.jtype, rb.qidx, snode, sp, srad, okind, opose, osize, pa, pb,
                               ptype, d_influence, d_safety, xi, d_cutoff, A, b, dist, wit, active)
        ok = True
        for k in range(P):
            if dist[k] < old[k]:
                ok = False
                break
        if ok:
            break
        if halvings >= max_halvings:
            for j in range(n):
                q_new[j] = q0[j]
            fk(rb, q_new, T)
            m_new = collision_rows(T, rb.parent, rb.jtype, rb.qidx, snode, sp, srad, okind, opose, osize, pa,
                                   pb, ptype, d_influence, d_safety, xi, d_cutoff, A, b, dist, wit, active)
            changed = 1.0
            break
        for j in range(n):
            out[j] *= 0.5
        halvings += 1
        changed = 1.0
    closest = -1
    best = np.inf
    for k in range(P):
        if dist[k] < best:
            best = dist[k]
            closest = k
    info[0] = m
    info[1] = status
    info[2] = halvings
    info[3] = changed
    info[4] = closest
    info[5] = m_new
    return m
