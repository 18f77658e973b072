"""The step projection never lets a row be violated, keeps limits and loops, and is the least change."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from cinegen_app.collision.projection import project_step, project_step_reference
from cinegen_app.collision.rows import evaluate


@st.composite
def problems(draw):
    n = draw(st.integers(2, 8))
    m = draw(st.integers(0, 10))
    seed = draw(st.integers(0, 2**31))
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(m, n)) * rng.uniform(0.0, 2.0, size=(m, 1))
    if m >= 2 and draw(st.booleans()):
        A[1] = A[0] * rng.uniform(0.5, 2.0)  # dependent rows
    b = -rng.uniform(0.0, 0.05, size=m)  # pairs outside their margin: dq = 0 is feasible
    dq = rng.normal(size=n) * rng.uniform(0.0, 0.3)
    free = (rng.random(n) > 0.2).astype(float)
    dq *= free
    lo = -rng.uniform(0.0, 0.2, size=n)
    hi = rng.uniform(0.0, 0.2, size=n)
    lo[rng.random(n) < 0.3] = -np.inf
    hi[rng.random(n) < 0.3] = np.inf
    k = draw(st.integers(0, max(0, int(free.sum()) - 1)))
    if k:
        J = rng.normal(size=(k, n)) * free
        _, s, Vt = np.linalg.svd(J)
        Bn = Vt[:int((s > 1e-9).sum())]
    else:
        Bn = np.zeros((0, n))
    return A, b, dq, Bn, free, lo, hi


@settings(max_examples=300, deadline=None)
@given(problems())
def test_projection_never_violates_a_row(problem):
    A, b, dq, Bn, free, lo, hi = problem
    n = dq.size
    out = np.zeros(n)
    status = project_step(np.ascontiguousarray(A), b, len(b), dq, np.ascontiguousarray(Bn), len(Bn), free,
                          lo, hi, out)
    assert np.all(A @ out >= b - 1e-9)
    assert np.all(out <= hi + 1e-12) and np.all(out >= lo - 1e-12)
    assert np.all(out[free == 0.0] == 0.0)  # locked joints never move
    if status >= 0:
        # least change, and the correction keeps the loops (orthogonal to their rows)
        assert np.allclose(Bn @ (out - dq), 0.0, atol=1e-9)
        ref = project_step_reference(A, b, dq, Bn, free, lo, hi)
        ref_ok = np.all(A @ ref >= b - 1e-7) and np.all(ref <= hi + 1e-7) and np.all(ref >= lo - 1e-7)
        if ref_ok:
            assert np.linalg.norm(out - dq) <= np.linalg.norm(ref - dq) + 1e-6


def test_feasible_step_is_untouched():
    A = np.array([[1.0, 0.0], [0.0, 1.0]])
    b = np.array([-0.1, -0.1])
    dq = np.array([0.05, -0.05])
    out = np.zeros(2)
    assert project_step(A, b, 2, dq, np.zeros((0, 2)), 0, np.ones(2), np.full(2, -1.0), np.full(2, 1.0), out) == 0
    assert np.array_equal(out, dq)


def test_panda_step_toward_an_obstacle_stops_at_the_damper(panda):
    """A joint step that drives the hand into the box: projected, no pair approaches faster
    than its damper allows, and the first-order distances stay above the margin."""
    _, kin, _, _, arrays = panda
    rng = np.random.default_rng(5)
    q = kin.home()
    for _ in range(30):
        res = evaluate(kin, arrays, q, 0.05, 0.01, 0.02)
        dq = rng.normal(size=kin.n) * 0.05
        out = np.zeros(kin.n)
        lo = kin.limits[:, 0] - q
        hi = kin.limits[:, 1] - q
        project_step(np.ascontiguousarray(res.A), res.b, len(res.b), dq, np.zeros((0, kin.n)), 0,
                     np.ones(kin.n), lo, hi, out)
        assert np.all(res.A @ out >= res.b - 1e-9)
        assert np.all(res.dist[res.active] + res.A @ out >= 0.01 - 1e-9) or np.any(res.b > 0)
        q = q + out
