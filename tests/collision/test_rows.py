"""Collision rows on the Panda: distance Jacobians vs finite differences, compiled vs numpy."""

from __future__ import annotations

import numpy as np
import pytest

from cinegen_app.collision.rows import collision_rows_reference, evaluate


def _random_q(kin, rng):
    return rng.uniform(kin.limits[:, 0], kin.limits[:, 1])


def test_distance_jacobian_matches_finite_differences(panda):
    _, kin, _, _, arrays = panda
    rng = np.random.default_rng(3)
    checked = 0
    for _ in range(8):
        q = _random_q(kin, rng)
        res = evaluate(kin, arrays, q, 100.0, 0.0, 1.0)  # every pair active
        assert res.A.shape == (arrays.n_pairs, kin.n)
        h = 1e-6
        for r, k in enumerate(res.active):
            if res.dist[k] < 1e-3:
                continue  # touching: the distance is not differentiable there
            fd = np.zeros(kin.n)
            for j in range(kin.n):
                e = np.zeros(kin.n)
                e[j] = h
                fd[j] = (evaluate(kin, arrays, q + e, 100.0, 0.0, 1.0).dist[k]
                         - evaluate(kin, arrays, q - e, 100.0, 0.0, 1.0).dist[k]) / (2 * h)
            assert np.allclose(res.A[r], fd, atol=2e-6), (k, arrays.pnode[k], res.A[r], fd)
            checked += 1
    assert checked > 50


def test_compiled_rows_match_the_numpy_reference(panda):
    _, kin, _, _, arrays = panda
    rng = np.random.default_rng(4)
    for _ in range(5):
        q = _random_q(kin, rng)
        a = evaluate(kin, arrays, q, 0.3, 0.02, 0.1)
        b = collision_rows_reference(kin, q, arrays, 0.3, 0.02, 0.1)
        exact = a.dist < 0.3  # farther pairs carry a bounding-sphere lower bound
        assert np.allclose(a.dist[exact], b.dist[exact], atol=1e-12)
        assert np.all(b.dist[~exact] >= 0.3) and np.all(a.dist[~exact] <= b.dist[~exact] + 1e-12)
        c = evaluate(kin, arrays, q, 0.3, 0.02, 0.1, d_cutoff=np.inf)  # no culling: all exact
        assert np.allclose(c.dist, b.dist, atol=1e-12)
        assert np.array_equal(a.active, b.active)
        assert np.allclose(a.A, b.A, atol=1e-12)
        assert np.allclose(a.b, b.b, atol=1e-12)


def test_damper_bound_follows_the_distance(panda):
    _, kin, _, _, arrays = panda
    res = evaluate(kin, arrays, kin.home(), 0.3, 0.02, 0.1)
    d = res.dist[res.active]
    assert np.all(d < 0.3) and np.all(np.delete(res.dist, res.active) >= 0.3)
    assert np.allclose(res.b, -0.1 * (d - 0.02) / (0.3 - 0.02))


def test_bad_margins_are_refused(panda):
    _, kin, _, _, arrays = panda
    with pytest.raises(ValueError, match="safety margin"):
        evaluate(kin, arrays, kin.home(), 0.01, 0.02, 0.005)
    with pytest.raises(ValueError, match="xi"):
        evaluate(kin, arrays, kin.home(), 0.05, 0.01, 0.1)
