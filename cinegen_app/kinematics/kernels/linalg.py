"""Compiled linear algebra of a step: damped inverse, small Jacobi SVD, rank-revealing QR, task-priority solve over levels."""

from __future__ import annotations

import math

import numpy as np

from .layout import inlined, kernel

@kernel
def _damped_inverse(s, rank_tol, eps, lam_max, lam_err2=0.0):
    """Damped reciprocal of a singular value: s / (s^2 + lambda^2), lambda growing as s falls below
    eps (Maciejewski & Klein, applied per singular value so one singular direction does not damp
    the others), plus lam_err2 on every singular value (Levenberg-Marquardt damping on the error
    norm, see `priority_solve`); 0 at or below the rank tolerance."""
    if s <= rank_tol:
        return 0.0
    lam2 = lam_err2
    if s < eps:
        x = s / eps
        lam2 += lam_max * lam_max * (1.0 - x * x)
    if lam2 == 0.0:
        return 1.0 / s
    return s / (s * s + lam2)


@kernel
def _jacobi_columns(M, R, tol):
    """One-sided (Hestenes) Jacobi: rotate the columns of M (p x k) in place until mutually
    orthogonal, accumulating the rotations in R (k x k, starts as I): M_in R = M_out."""
    p, k = M.shape
    d = np.empty(k)  # squared column norms, recomputed each sweep, updated by each rotation
    for sweep in range(60):
        off = 0.0
        for i in range(k):
            acc = 0.0
            for r in range(p):
                acc += M[r, i] * M[r, i]
            d[i] = acc
        for i in range(k - 1):
            for j in range(i + 1, k):
                a = d[i]
                b = d[j]
                g = 0.0
                for r in range(p):
                    g += M[r, i] * M[r, j]
                ab = a * b
                if ab <= 1e-300 or abs(g) <= tol * math.sqrt(ab):
                    continue
                off = max(off, abs(g) / math.sqrt(ab))
                zeta = (b - a) / (2.0 * g)
                t = math.copysign(1.0, zeta) / (abs(zeta) + math.sqrt(1.0 + zeta * zeta))
                c = 1.0 / math.sqrt(1.0 + t * t)
                sn = c * t
                d[i] = a - t * g  # the rotated columns' squared norms (g' = 0)
                d[j] = b + t * g
                for r in range(p):
                    x = M[r, i]
                    y = M[r, j]
                    M[r, i] = c * x - sn * y
                    M[r, j] = sn * x + c * y
                for r in range(R.shape[0]):  # R with no rows: the rotations are not kept
                    x = R[r, i]
                    y = R[r, j]
                    R[r, i] = c * x - sn * y
                    R[r, j] = sn * x + c * y
        if off <= tol:
            break


@kernel
def small_svd(A):
    """Thin SVD like np.linalg.svd(A, full_matrices=False): U (m,k), s (k,), Vt (k,n), k = min(m, n),
    singular values descending. One-sided Jacobi for small k (fast, accurate for tiny matrices),
    LAPACK otherwise."""
    m, n = A.shape
    k = min(m, n)
    if k > 8:
        return np.linalg.svd(A, full_matrices=False)
    R = np.zeros((k, k))
    for i in range(k):
        R[i, i] = 1.0
    if m <= n:  # A^T (n x m) = Q R^T: A = R S (Q/S)^T
        M = np.empty((n, m))
        for i in range(m):
            for j in range(n):
                M[j, i] = A[i, j]
    else:  # A (m x n) = Q R^T: A = (Q/S) S R^T
        M = A.copy()
    _jacobi_columns(M, R, 1e-13)
    p = M.shape[0]
    s = np.empty(k)
    for i in range(k):
        acc = 0.0
        for r in range(p):
            acc += M[r, i] * M[r, i]
        s[i] = math.sqrt(acc)
    # descending order by insertion sort, by hand: a handful of values, and np.argsort would
    # compile numba's quicksort (about 1.5 s of a cold start) for them
    order = np.empty(k, dtype=np.int64)
    for i in range(k):
        c = i - 1
        while c >= 0 and s[order[c]] < s[i]:
            order[c + 1] = order[c]
            c -= 1
        order[c + 1] = i
    U = np.zeros((m, k))
    Vt = np.zeros((k, n))
    s_sorted = np.empty(k)
    for c in range(k):
        i = order[c]
        si = s[i]
        s_sorted[c] = si
        inv = 1.0 / si if si > 1e-300 else 0.0
        if m <= n:
            for r in range(m):
                U[r, c] = R[r, i]
            for r in range(n):
                Vt[c, r] = M[r, i] * inv
        else:
            for r in range(m):
                U[r, c] = M[r, i] * inv
            for r in range(n):
                Vt[c, r] = R[r, i]
    return U, s_sorted, Vt


@kernel
def cholesky_solve(G, y, k):
    """Solve G[:k, :k] x = y[:k] in place for a symmetric positive definite G: its lower triangle
    is overwritten by the Cholesky factor L (G = L L^T, pivots floored at 1e-150), y by x."""
    for i in range(k):
        for j in range(i + 1):
            acc = G[i, j]
            for p in range(j):
                acc -= G[i, p] * G[j, p]
            if i == j:
                G[i, i] = math.sqrt(max(acc, 1e-300))
            else:
                G[i, j] = acc / G[j, j]
    for i in range(k):
        acc = y[i]
        for p in range(i):
            acc -= G[i, p] * y[p]
        y[i] = acc / G[i, i]
    for i in range(k - 1, -1, -1):
        acc = y[i]
        for p in range(i + 1, k):
            acc -= G[p, i] * y[p]
        y[i] = acc / G[i, i]


@kernel
def singular_values(A, freef, out):
    """Singular values of A with the columns of non-free joints zeroed (freef 0), largest first,
    into out[:min(m, n)]; returns min(m, n). One-sided Jacobi without the singular vectors (half
    the work of `small_svd`) for small blocks, LAPACK otherwise."""
    m, n = A.shape
    k = min(m, n)
    if k > 8:
        Af = np.empty((m, n))
        for i in range(m):
            for j in range(n):
                Af[i, j] = A[i, j] * freef[j]
        s = np.linalg.svd(Af, full_matrices=False)[1]
        for i in range(k):
            out[i] = s[i]
        return k
    if m <= n:  # the columns of A^T
        M = np.empty((n, m))
        for i in range(m):
            for j in range(n):
                M[j, i] = A[i, j] * freef[j]
    else:
        M = np.empty((m, n))
        for i in range(m):
            for j in range(n):
                M[i, j] = A[i, j] * freef[j]
    _jacobi_columns(M, np.empty((0, k)), 1e-13)
    p = M.shape[0]
    for i in range(k):
        acc = 0.0
        for r in range(p):
            acc += M[r, i] * M[r, i]
        x = math.sqrt(acc)
        c = i - 1  # insertion sort, descending: a handful of values
        while c >= 0 and out[c] < x:
            out[c + 1] = out[c]
            c -= 1
        out[c + 1] = x
    return k


@kernel
def loop_block(A, v, rank_tol, eps, lam, dq, B):
    """Damped minimum-norm least squares for the loop rows by rank-revealing QR.

    Householder QR with column pivoting of A^T (n x m): A^T P = Q R, rank r where the pivot norm
    falls to rank_tol (redundant loop equations, e.g. a planar loop's out-of-plane rows). Writes
    dq = argmin |A dq - v|^2 + lambda^2 |dq|^2 over the row space of A (lambda grows as the last
    pivot |R_rr| falls below eps, as for singular values) and B[:r] = an orthonormal basis of the
    row space (rows). Returns r. Much cheaper than an SVD for the tall loop blocks.
    """
    m, n = A.shape
    M = np.empty((n, m))
    for i in range(m):
        for j in range(n):
            M[j, i] = A[i, j]
    perm = np.arange(m)
    kmax = min(n, m)
    V = np.zeros((n, kmax))
    beta = np.zeros(kmax)
    r = 0
    for k in range(kmax):
        best = k
        bn = -1.0
        for c in range(k, m):
            acc = 0.0
            for i in range(k, n):
                acc += M[i, c] * M[i, c]
            if acc > bn:
                bn = acc
                best = c
        if math.sqrt(bn) <= rank_tol:
            break
        if best != k:
            for i in range(n):
                tmp = M[i, k]
                M[i, k] = M[i, best]
                M[i, best] = tmp
            tmp2 = perm[k]
            perm[k] = perm[best]
            perm[best] = tmp2
        norm = math.sqrt(bn)
        alpha = -norm if M[k, k] >= 0 else norm
        for i in range(k, n):
            V[i, k] = M[i, k]
        V[k, k] -= alpha
        vn = 0.0
        for i in range(k, n):
            vn += V[i, k] * V[i, k]
        b = 2.0 / vn if vn > 0 else 0.0
        beta[k] = b
        for c in range(k, m):
            acc = 0.0
            for i in range(k, n):
                acc += V[i, k] * M[i, c]
            acc *= b
            for i in range(k, n):
                M[i, c] -= acc * V[i, k]
        r += 1
    if r == 0:
        return 0
    # orthonormal basis of the row space: Q e_i, i < r
    x = np.empty(n)
    for i in range(r):
        for j in range(n):
            x[j] = 0.0
        x[i] = 1.0
        for k in range(r - 1, -1, -1):
            acc = 0.0
            for j in range(k, n):
                acc += V[j, k] * x[j]
            acc *= beta[k]
            for j in range(k, n):
                x[j] -= acc * V[j, k]
        for j in range(n):
            B[i, j] = x[j]
    # (R R^T + lambda^2 I) y = R w, w = P^T v, with R = the upper trapezoid M[:r, :]
    G = np.zeros((r, r))
    rhs = np.zeros(r)
    for i in range(r):
        for c in range(i, m):
            rhs[i] += M[i, c] * v[perm[c]]
        for j in range(i, r):
            acc = 0.0
            for c in range(j, m):
                acc += M[i, c] * M[j, c]
            G[i, j] = acc
            G[j, i] = acc
    last = abs(M[r - 1, r - 1])
    if last < eps:
        x2 = last / eps
        lam2 = lam * lam * (1.0 - x2 * x2)
        for i in range(r):
            G[i, i] += lam2
    y = rhs
    cholesky_solve(G, y, int(r))
    for i in range(r):
        for j in range(n):
            dq[j] += y[i] * B[i, j]
    return r


@inlined
def priority_solve(J1, v1, J2, v2, freef, z, rank_tol, eps, lam1, lam2, dq, dqn, sv_out, lam_err2=0.0):
    """Task-priority damped least squares with every target row on one level (see
    `priority_solve_levels`, which this is with one level)."""
    return priority_solve_levels(J1, v1, J2, v2, np.zeros(J2.shape[0], dtype=np.int64), int(1), freef, z,
                                 rank_tol, eps, lam1, lam2, dq, dqn, sv_out, lam_err2)


@kernel
def priority_solve_levels(J1, v1, J2, v2, rlev, nlev, freef, z, rank_tol, eps, lam1, lam2, dq, dqn,
                          sv_out, lam_err2=0.0):
    """Task-priority damped least squares over the loop block and nlev target levels.

    Target row i belongs to level rlev[i] (0 first). lam_err2 adds a damping lambda^2 to every
    singular value of the target blocks (0: none): the solve sets it in proportion to the squared
    error norm, as Levenberg-Marquardt in Chan and Lawrence's form (lambda^2 = k E, E = |e|^2 / 2;
    roboticstoolbox `ik_LM` method "chan"), so far targets take cautious steps and near ones
    Gauss-Newton ones.

    dq = J1f^+ v1, then for each level l in order dq += (Jlf P)^+ (vl - Jlf dq), P the projector
    on the null space of the loops and of every level above (Siciliano & Slotine's recursive
    task priority); dqn = P z (the secondary objective projected on the null space of all),
    where Jif = Ji with the columns of non-free joints zeroed. Returns the number of singular
    values (of every level's projected block, largest first) written to sv_out.
    """
    n = freef.shape[0]
    m1 = J1.shape[0]
    m2 = J2.shape[0]
    for j in range(n):
        dq[j] = 0.0
    kmax = min(m1, n) + min(m2, n)
    B = np.empty((kmax, n))
    nb = 0
    if m1 > 0:
        A = np.empty((m1, n))
        for i in range(m1):
            for j in range(n):
                A[i, j] = J1[i, j] * freef[j]
        nb = loop_block(A, v1, rank_tol, eps, lam1, dq, B)
    nsv = 0
    for lv in range(nlev):
        ml = 0
        for i in range(m2):
            if rlev[i] == lv:
                ml += 1
        if ml == 0:
            continue
        A2 = np.empty((ml, n))
        res = np.empty(ml)
        r = 0
        for i in range(m2):
            if rlev[i] == lv:
                acc = v2[i]
                for j in range(n):
                    a = J2[i, j] * freef[j]
                    A2[r, j] = a
                    acc -= a * dq[j]
                res[r] = acc
                r += 1
        if nb > 0:  # A2 <- A2 (I - B^T B)
            G = np.empty(nb)
            for i in range(ml):
                for b in range(nb):
                    acc = 0.0
                    for j in range(n):
                        acc += A2[i, j] * B[b, j]
                    G[b] = acc
                for b in range(nb):
                    g = G[b]
                    for j in range(n):
                        A2[i, j] -= g * B[b, j]
        U2, s2, Vt2 = small_svd(A2)
        for i in range(s2.shape[0]):
            sv_out[nsv + i] = s2[i]
            if s2[i] > rank_tol:
                f = _damped_inverse(s2[i], rank_tol, eps, lam2, lam_err2)
                c = 0.0
                for rr in range(ml):
                    c += U2[rr, i] * res[rr]
                c *= f
                for j in range(n):
                    dq[j] += c * Vt2[i, j]
                if nb < kmax:
                    for j in range(n):
                        B[nb, j] = Vt2[i, j]
                    nb += 1
        nsv += s2.shape[0]
    if nlev > 1:  # every level's values together, largest first (insertion sort: a handful)
        for i in range(1, nsv):
            x = sv_out[i]
            k = i - 1
            while k >= 0 and sv_out[k] < x:
                sv_out[k + 1] = sv_out[k]
                k -= 1
            sv_out[k + 1] = x
    # secondary objective in the remaining null space
    for j in range(n):
        dqn[j] = z[j] * freef[j]
    for b in range(nb):
        acc = 0.0
        for j in range(n):
            acc += B[b, j] * dqn[j]
        for j in range(n):
            dqn[j] -= acc * B[b, j]
    for j in range(n):  # SVD round-off may leave ~1e-17 in zeroed columns: locked means locked
        dqn[j] *= freef[j]
        dq[j] *= freef[j]
    return nsv
