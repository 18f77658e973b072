"""The compiled linear algebra of the solver step against numpy (pinv, svd)."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from cinegen_app.kinematics import kernels as K


def run_priority(J1, v1, J2, v2, free=None, z=None, eps=1e-6, lam1=0.0, lam2=0.0, rank_tol=1e-10):
    n = J1.shape[1] if J1.size else J2.shape[1]
    free = np.ones(n) if free is None else free.astype(float)
    z = np.zeros(n) if z is None else z
    dq, dqn, sv = np.zeros(n), np.zeros(n), np.zeros(max(J2.shape[0], 1))
    nsv = K.priority_solve(np.ascontiguousarray(J1), v1, np.ascontiguousarray(J2), v2, free, z, rank_tol,
                           eps, lam1, lam2, dq, dqn, sv)
    return dq, dqn, sv[:nsv]


def pinv_priority(J1, v1, J2, v2, z):
    """Truth: the task-priority formula written with numpy.linalg.pinv."""
    n = J2.shape[1]
    P1 = np.linalg.pinv(J1, rcond=1e-12) if J1.size else np.zeros((n, 0))
    dq1 = P1 @ v1 if J1.size else np.zeros(n)
    N1 = np.eye(n) - (P1 @ J1 if J1.size else 0)
    A = J2 @ N1
    PA = np.linalg.pinv(A, rcond=1e-10)
    dq = dq1 + PA @ (v2 - J2 @ dq1)
    N2 = N1 - PA @ A
    return dq, N2 @ z


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 10_000), st.integers(0, 12), st.integers(1, 6), st.integers(6, 16))
def test_priority_solve_equals_pinv_formula(seed, m1, m2, n):
    """Truth: numpy pinv task-priority solution and null-space projection (undamped regime), with
    and without redundant loop rows."""
    rng = np.random.default_rng(seed)
    m1 = min(m1, n - 1)
    J1 = rng.normal(size=(m1, n))
    if m1 >= 3:
        J1[-1] = J1[0] - 2 * J1[1]  # a redundant equation
    v1 = J1 @ rng.normal(size=n)  # consistent, like a closable loop
    J2 = rng.normal(size=(m2, n))
    v2 = rng.normal(size=m2)
    z = rng.normal(size=n)
    dq, dqn, sv = run_priority(J1, v1, J2, v2, z=z)
    ref_dq, ref_dqn = pinv_priority(J1, v1, J2, v2, z)
    assert np.allclose(dq, ref_dq, atol=1e-8)
    assert np.allclose(dqn, ref_dqn, atol=1e-8)
    if m1:
        assert np.allclose(J1 @ dqn, 0, atol=1e-9)  # the secondary motion leaves loops alone


def test_locked_columns_never_move():
    """Truth: the lock contract: zeroed (locked) columns get exactly zero motion."""
    rng = np.random.default_rng(1)
    J1, J2 = rng.normal(size=(4, 9)), rng.normal(size=(6, 9))
    free = np.ones(9, dtype=bool)
    free[[2, 5]] = False
    dq, dqn, _ = run_priority(J1, J1 @ rng.normal(size=9), J2, rng.normal(size=6), free=free, z=rng.normal(size=9))
    assert dq[2] == dq[5] == dqn[2] == dqn[5] == 0.0


def test_damping_follows_maciejewski_klein_per_singular_value():
    """Truth: the damped inverse s / (s^2 + lambda^2), lambda^2 = lambda_max^2 (1 - (s/eps)^2) below
    eps, applied per singular value (numpy SVD), for a task with one tiny singular value."""
    rng = np.random.default_rng(2)
    U, _ = np.linalg.qr(rng.normal(size=(6, 6)))
    V, _ = np.linalg.qr(rng.normal(size=(7, 7)))
    s = np.array([2.0, 1.0, 0.5, 0.3, 0.1, 0.004])
    J2 = U @ np.diag(s) @ V[:, :6].T
    v2 = rng.normal(size=6)
    eps, lam = 0.02, 0.05
    dq, _, sv = run_priority(np.zeros((0, 7)), np.zeros(0), J2, v2, eps=eps, lam2=lam)
    lam2 = np.where(s < eps, lam ** 2 * (1 - (s / eps) ** 2), 0.0)
    ref = V[:, :6] @ ((s / (s ** 2 + lam2)) * (U.T @ v2))
    assert np.allclose(dq, ref, atol=1e-12)
    assert np.allclose(sv, s, atol=1e-12)


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 10_000), st.integers(1, 12), st.integers(1, 40))
def test_small_svd_matches_numpy(seed, m, n):
    """Truth: numpy.linalg.svd (singular values; reconstruction; orthonormal singular vectors)."""
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(m, n))
    if m > 2 and n > 2:
        A[:, 0] = A[:, 1]  # rank deficient
    U, s, Vt = K.small_svd(A)
    assert np.allclose(s, np.linalg.svd(A, compute_uv=False), atol=1e-12)
    assert np.allclose((U * s) @ Vt, A, atol=1e-12)
    big = s > 1e-9
    assert np.allclose(Vt[big] @ Vt[big].T, np.eye(big.sum()), atol=1e-10)


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 10_000), st.integers(1, 9), st.integers(1, 12), st.floats(1e-8, 1.0))
def test_damped_normal_solve_matches_the_svd_formula(seed, m, n, mu):
    """Truth: numpy.linalg.svd: dq = V diag(s / (s^2 + mu)) U^T v for A with the non-free columns
    zeroed, for wide and tall blocks, rank-deficient ones and locked columns."""
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(m, n))
    if m > 2 and n > 2:
        A[:, 0] = A[:, 1]  # rank deficient
    v = rng.normal(size=m)
    freef = (rng.uniform(size=n) > 0.25).astype(float)
    k = min(m, n)
    G, y, dq = np.empty((k, k)), np.empty(k), np.empty(n)
    K.damped_normal_solve(A, v, freef, mu, G, y, dq)
    U, s, Vt = np.linalg.svd(A * freef, full_matrices=False)
    # the rank deficiency is exact by construction: numpy's round-off singular values (~1e-16) are
    # zeros, or with mu = 1e-8 they would add s / mu ~ 1e-8 of noise directions to the reference
    s = np.where(s > 1e-12 * max(1.0, s.max()), s, 0.0)
    ref = Vt.T @ ((s / (s ** 2 + mu)) * (U.T @ v))
    assert np.allclose(dq, ref, atol=1e-9 * max(1.0, np.abs(ref).max()))
    assert np.all(dq[freef == 0.0] == 0.0)


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 10_000), st.integers(1, 12), st.integers(1, 14))
def test_singular_values_match_numpy(seed, m, n):
    """Truth: numpy.linalg.svd of A with the non-free columns zeroed (Jacobi below 9 values,
    LAPACK above)."""
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(m, n))
    freef = (rng.uniform(size=n) > 0.2).astype(float)
    out = np.full(min(m, n), np.nan)
    k = K.singular_values(A, freef, out)
    assert k == min(m, n)
    assert np.allclose(out, np.linalg.svd(A * freef, compute_uv=False), atol=1e-12)


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**31 - 1), st.sampled_from([1e-6, 1e-3, 0.2]), st.booleans())
def test_sanitize_targets_takes_the_closest_rotation(seed, noise, reflect):
    """Truth: numpy's SVD polar factor U V^T (det +1: the smallest singular direction flipped for
    a reflection) of a target rotation that is off by `noise` (or mirrored): the same rotation, or
    for a reflection one as close to it; compiled and plain Python alike, the position and the
    last row kept."""
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(3, 3))
    Q0, _ = np.linalg.qr(A)
    M = Q0 @ np.diag([1.0, 1.0, -1.0 if reflect else 1.0]) + rng.normal(0.0, noise, (3, 3))
    U, _, Vt = np.linalg.svd(M)
    if np.linalg.det(U @ Vt) < 0:
        U[:, 2] = -U[:, 2]
    want = U @ Vt
    for run in (K.sanitize_targets, K.sanitize_targets.py_func):
        tp = np.zeros((1, 4, 4))
        tp[0, :3, :3] = M
        tp[0, :3, 3] = [0.1, -0.2, 0.3]
        tp[0, 3, 3] = 1.0
        assert run(tp, 10.0) == 0
        R = tp[0, :3, :3]
        assert np.abs(R @ R.T - np.eye(3)).max() < 1e-12 and abs(np.linalg.det(R) - 1.0) < 1e-12
        if reflect:  # which direction flips is ill-conditioned (near-equal singular values): as close
            assert np.linalg.norm(R - M) < np.linalg.norm(want - M) + 1e-12
        else:  # the polar factor of a non-singular matrix is unique
            assert np.abs(R - want).max() < 1e-9
        assert np.allclose(tp[0, :3, 3], [0.1, -0.2, 0.3]) and np.array_equal(tp[0, 3], [0.0, 0.0, 0.0, 1.0])
