"""Python reference of a collision-avoiding solver step: `Solver.step`, then the row projection.

    q_new, res, rows, status = avoid_step(solver, arrays, q, targets)

What the compiled step kernel does once the rows are inside it, in readable form and through
public APIs only: the unconstrained step dq = Solver.step(q, targets).q - q (loops, locks,
limits, targets, null-space objective), the collision rows at q, then `project_step` of dq in
the null space of the loop rows (free joints only) with the joint limits as bounds. Loops are
re-closed afterwards by a few solver iterations without targets (second-order drift of the
correction). The step is halved while a pair would end more than 0.1 mm inside its margin and
closer than its current distance (the rows hold to first order only), and dropped after
`max_halvings`.
"""

from __future__ import annotations

import numpy as np

from .bundle import CollisionArrays
from .projection import project_step
from .rows import DEFAULT_INFLUENCE, DEFAULT_SAFETY, DEFAULT_XI, RowsResult, evaluate

__all__ = ["avoid_step", "loop_row_basis"]


def loop_row_basis(kin, q, free, tol: float = 1e-9) -> np.ndarray:
    """Orthonormal rows spanning the loop-closure rows restricted to the free joints, (k, n)."""
    from ..kinematics.analysis import loop_jacobian

    J1 = loop_jacobian(kin, q) * free
    if J1.shape[0] == 0:
        return np.zeros((0, kin.n))
    _, s, Vt = np.linalg.svd(J1, full_matrices=False)
    return np.ascontiguousarray(Vt[: int((s > tol).sum())])


def avoid_step(solver, arrays: CollisionArrays, q, targets=None, locked=None,
               d_influence: float = DEFAULT_INFLUENCE, d_safety: float = DEFAULT_SAFETY,
               xi: float = DEFAULT_XI, d_cutoff: float = np.inf, max_halvings: int = 10):
    """(q after the step, the SolveResult of the unconstrained step, the rows at q, projection
    status: active constraints, or -1 when the safety net scaled the step)."""
    kin = solver.kin
    q = kin.clip(np.asarray(q, dtype=float))
    res = solver.step(q, targets, locked, avoid=False)
    dq = res.q - q
    rows: RowsResult = evaluate(kin, arrays, q, d_influence, d_safety, xi, d_cutoff)
    free = np.ones(kin.n)
    for j in (locked or {}):
        free[kin.joint_index[j]] = 0.0
    dq *= free
    Bn = loop_row_basis(kin, q, free)
    out = np.zeros(kin.n)
    status = project_step(np.ascontiguousarray(rows.A), np.ascontiguousarray(rows.b), len(rows.b), dq,
                          Bn, len(Bn), free, kin.limits[:, 0] - q, kin.limits[:, 1] - q, out)
    # second order: a row holds to first order only; halve while any pair ends up more than
    # 0.1 mm inside its margin and closer than where it started (a pair already inside may not
    # approach at all: no creep over many steps; scaling keeps every row and limit satisfied)
    floor = np.minimum(rows.dist, d_safety - 1e-4)
    for _ in range(max_halvings):
        q_new = kin.clip(q + out)
        if np.all(evaluate(kin, arrays, q_new, d_influence, d_safety, xi).dist >= floor):
            break
        out *= 0.5
    else:
        q_new = q.copy()
    if kin.loops and not np.array_equal(out, dq):
        fixed = {j: q_new[kin.joint_index[j]] for j in (locked or {})}
        q_new = solver.solve(q_new, {}, fixed, max_iterations=5, avoid=False).q
    return q_new, res, rows, status
