"""The dragged task's Jacobian restricted to the mechanism's motions (singularity look-ahead and guard)."""

from __future__ import annotations

import math

from .fk import fk, node_jacobian
from .layout import inlined, kernel
from .linalg import singular_values
from .rows import loop_rows


@kernel
def projected_task_jacobian(rb, lp, q, k, rows, freef, rank_tol, T, J1, v1, lerr, Ja, Jb, Jn, out, sv):
    """out[:rows] = the first `rows` rows of node k's base-frame Jacobian at q times the
    projector on the motions that keep every loop closed and the non-free columns (freef 0) still:
    J D (I - Vr^T Vr), D = diag(freef), Vr an orthonormal basis of the row space of the loop rows
    J1 D (rank decided by rank_tol on the part of each row independent of the rows before it).
    Equal to J B B^T for an orthonormal basis B of those motions (`analysis.constrained_basis`).
    Without loop rows: J D. sv[:min(rows, n)] gets its singular values, largest first; T the
    poses of every node (3x4); J1 is overwritten."""
    fk(rb, q, T)
    node_jacobian(rb, T, k, Jn)
    n = q.shape[0]
    for r in range(rows):
        for c in range(n):
            out[r, c] = Jn[r, c] * freef[c]
    m1 = J1.shape[0]
    if m1 > 0:
        _project_on_loops(rb, lp, T, rows, freef, rank_tol, J1, v1, lerr, Ja, Jb, out)
    singular_values(out, freef, sv)


@inlined
def _project_on_loops(rb, lp, T, rows, freef, rank_tol, J1, v1, lerr, Ja, Jb, out):
    """out[:rows] times the projector on the null space of the loop rows J1 D (see above)."""
    n = out.shape[1]
    m1 = J1.shape[0]
    loop_rows(rb, T, lp, bool(True), J1, v1, lerr, Ja, Jb)
    # An orthonormal basis of the row space of J1 D, built in J1's rows by Gram-Schmidt, each row
    # orthogonalised twice against the ones kept (twice is enough for orthogonality to rounding)
    # and kept when what remains exceeds rank_tol; then out -= (out v) v for each. Hand-written:
    # O(m^2 n), a few microseconds, where an SVD of the loop rows costs ~30 us (LAPACK's set-up).
    kept = 0
    for i in range(m1):
        for c in range(n):
            J1[i, c] *= freef[c]
        for _ in range(2):
            for j in range(kept):
                _remove_along(J1, i, J1, j)
        norm = 0.0
        for c in range(n):
            norm += J1[i, c] * J1[i, c]
        norm = math.sqrt(norm)
        if norm <= rank_tol:
            continue
        for c in range(n):
            J1[kept, c] = J1[i, c] / norm
        kept += 1
    for j in range(kept):
        for r in range(rows):
            _remove_along(out, r, J1, j)


@kernel
def _remove_along(A, i, V, j):
    """A[i] -= (A[i] . V[j]) V[j] for a unit row V[j]."""
    n = A.shape[1]
    acc = 0.0
    for c in range(n):
        acc += A[i, c] * V[j, c]
    for c in range(n):
        A[i, c] -= acc * V[j, c]
