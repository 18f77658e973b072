"""Least-change projection of a solver step onto the collision rows, inside the loop null space.

Given the step dq the task-priority solver proposes (loops, locks, targets, null-space objective
already in it), find

    dq' = argmin ||dq' - dq||^2   subject to   A dq' >= b            (collision rows)
                                               lo <= dq' <= hi       (joint limits, per step)
                                               dq' - dq in null(J_loops), locked joints fixed

The correction dq' - dq is confined to P = F - B^T B (F: the free-joint mask, B: orthonormal
rows spanning the loop-closure rows with the free columns only), so the loops stay closed to
first order and locked joints never move. With M_i = P a_i the problem is the projection of the
origin onto a polyhedron; it is solved by a dual active set (add the most violated constraint,
solve the equality-constrained projection on the active set, drop constraints whose
multiplier turns negative; Goldfarb & Idnani, Math. Programming 27, 1983, in its simplest
form). Written by hand: it runs inside the compiled step kernel, where no QP library reaches.

Safety net: when the active set has not converged (iteration cap, contradictory rows), the
result is scaled towards zero until every row with b <= 0 holds (dq' = 0 satisfies those:
b <= 0 means the pair is outside its safety margin). Scaling a feasible dq' by s in [0, 1] also
keeps it feasible for those rows and within the limits (0 is within them), so the solver's
later uniform step scaling and halving never break a row.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["project_step", "project_step_reference", "PROJ_TOL"]

#: Feasibility tolerance of a row, m per step.
PROJ_TOL = 1e-12


@njit(cache=True)
def _null_project(v, Bn, nb, free, out):
    """out = (F - B^T B) v."""
    n = v.shape[0]
    for j in range(n):
        out[j] = v[j] * free[j]
    for r in range(nb):
        acc = 0.0
        for j in range(n):
            acc += Bn[r, j] * out[j]
        for j in range(n):
            out[j] -= acc * Bn[r, j]
    for j in range(n):
        out[j] *= free[j]


@njit(cache=True, inline="always")  # compiled into its one caller
def _solve_active(M, c, W, w, lam):
    """lam[:w] solving G lam = c[W], G = M[W] M[W]^T (Cholesky, tiny ridge for dependent rows)."""
    n = M.shape[1]
    G = np.empty((w, w))
    for i in range(w):
        for j in range(i + 1):
            acc = 0.0
            for k in range(n):
                acc += M[W[i], k] * M[W[j], k]
            G[i, j] = acc
            G[j, i] = acc
    L = np.zeros((w, w))
    tr = 0.0
    for i in range(w):
        tr += G[i, i]
    ridge = 1e-12 * (tr / max(w, 1)) + 1e-300
    for i in range(w):
        for j in range(i + 1):
            acc = G[i, j]
            if i == j:
                acc += ridge
            for k in range(j):
                acc -= L[i, k] * L[j, k]
            if i == j:
                L[i, i] = math.sqrt(max(acc, ridge))
            else:
                L[i, j] = acc / L[j, j]
    y = np.empty(w)
    for i in range(w):
        acc = c[W[i]]
        for k in range(i):
            acc -= L[i, k] * y[k]
        y[i] = acc / L[i, i]
    for i in range(w - 1, -1, -1):
        acc = y[i]
        for k in range(i + 1, w):
            acc -= L[k, i] * lam[k]
        lam[i] = acc / L[i, i]


@njit(cache=True)
def project_step(A, b, m, dq, Bn, nb, free, lo, hi, out):
    """out = the projected step (see the module). A[:m], b[:m] rows; Bn[:nb] loop row basis;
    free[n] 1.0 / 0.0; lo, hi per-joint step bounds (may be +-inf). Returns the number of active
    constraints at the solution, or -1 when the safety net had to scale the step or a row stays
    violated (a pair inside its margin that no free motion can separate)."""
    n = dq.shape[0]
    # candidate constraints M_k . delta >= c_k: the m rows, then upper and lower joint bounds
    mc = m + 2 * n
    M = np.zeros((mc, n))
    c = np.full(mc, -np.inf)
    tmp = np.empty(n)
    for i in range(m):
        _null_project(A[i], Bn, nb, free, M[i])
        acc = b[i]
        for j in range(n):
            acc -= A[i, j] * dq[j]
        c[i] = acc
    e = np.zeros(n)
    for j in range(n):
        if free[j] > 0.0:
            e[j] = 1.0
            _null_project(e, Bn, nb, free, tmp)
            e[j] = 0.0
            if hi[j] < np.inf:
                for k in range(n):
                    M[m + j, k] = -tmp[k]
                c[m + j] = -(hi[j] - dq[j])
            if lo[j] > -np.inf:
                for k in range(n):
                    M[m + n + j, k] = tmp[k]
                c[m + n + j] = lo[j] - dq[j]
    nrm = np.zeros(mc)
    for k in range(mc):
        acc = 0.0
        for j in range(n):
            acc += M[k, j] * M[k, j]
        nrm[k] = acc
    W = np.empty(mc, dtype=np.int64)
    inW = np.zeros(mc, dtype=np.bool_)
    lam = np.zeros(mc)
    delta = np.zeros(n)
    w = 0
    converged = False
    for it in range(3 * mc + 3):
        # most violated constraint
        worst = -1
        wv = PROJ_TOL
        for k in range(mc):
            if c[k] == -np.inf or inW[k] or nrm[k] < 1e-24:
                continue  # inactive bound, active already, or a row no joint can change
            v = c[k]
            for j in range(n):
                v -= M[k, j] * delta[j]
            if v > wv:
                wv = v
                worst = k
        if worst < 0:
            converged = True
            break
        W[w] = worst
        inW[worst] = True
        w += 1
        while w > 0:
            _solve_active(M, c, W, w, lam)
            neg = -1
            nv = 0.0
            for i in range(w):
                if lam[i] < nv:
                    nv = lam[i]
                    neg = i
            if neg < 0:
                break
            inW[W[neg]] = False
            for i in range(neg, w - 1):
                W[i] = W[i + 1]
            w -= 1
        for j in range(n):
            delta[j] = 0.0
        for i in range(w):
            for j in range(n):
                delta[j] += lam[i] * M[W[i], j]
    for j in range(n):
        out[j] = dq[j] + delta[j]
    # safety net: every row with b <= 0 holds and every bound, whatever happened above
    s = 1.0
    for i in range(m):
        v = 0.0
        for j in range(n):
            v += A[i, j] * out[j]
        if v < b[i] - PROJ_TOL and b[i] <= 0.0 and v < 0.0:
            f = b[i] / v
            if f < s:
                s = f
    for j in range(n):
        x = out[j]
        if x > hi[j] + PROJ_TOL and hi[j] >= 0.0:
            s = min(s, hi[j] / x)
        elif x < lo[j] - PROJ_TOL and lo[j] <= 0.0:
            s = min(s, lo[j] / x)
        elif x > hi[j]:  # round-off of an active bound
            out[j] = hi[j]
        elif x < lo[j]:
            out[j] = lo[j]
    if s < 1.0:
        s = max(s, 0.0)
        for j in range(n):
            out[j] *= s
        if s < 1.0 - 1e-9:  # more than the active set's round-off
            converged = False
    for i in range(m):  # rows with b > 0 no motion could satisfy (pair already inside its margin)
        v = 0.0
        for j in range(n):
            v += A[i, j] * out[j]
        if v < b[i] - 1e-9:
            converged = False
    return w if converged else -1


def project_step_reference(A, b, dq, Bn=None, free=None, lo=None, hi=None) -> np.ndarray:
    """The same projection by scipy's SLSQP (slow; the tests' independent optimum)."""
    from scipy.optimize import minimize

    A = np.asarray(A, dtype=float).reshape(-1, len(dq))
    dq = np.asarray(dq, dtype=float)
    n = dq.size
    F = np.diag(np.ones(n) if free is None else np.asarray(free, dtype=float))
    Bn = np.zeros((0, n)) if Bn is None else np.asarray(Bn, dtype=float).reshape(-1, n)
    P = F - Bn.T @ Bn
    lo = np.full(n, -np.inf) if lo is None else np.asarray(lo, dtype=float)
    hi = np.full(n, np.inf) if hi is None else np.asarray(hi, dtype=float)

    def x_of(y):
        return dq + P @ y

    cons = [{"type": "ineq", "fun": lambda y: A @ x_of(y) - b, "jac": lambda y: A @ P}]
    fin_hi, fin_lo = np.isfinite(hi), np.isfinite(lo)
    if fin_hi.any():
        cons.append({"type": "ineq", "fun": lambda y: (hi - x_of(y))[fin_hi], "jac": lambda y: -P[fin_hi]})
    if fin_lo.any():
        cons.append({"type": "ineq", "fun": lambda y: (x_of(y) - lo)[fin_lo], "jac": lambda y: P[fin_lo]})
    res = minimize(lambda y: float((P @ y) @ (P @ y)), np.zeros(n), jac=lambda y: 2 * P @ (P @ y),
                   constraints=cons, method="SLSQP", options={"ftol": 1e-14, "maxiter": 500})
    return x_of(res.x)
