"""Vectorised numpy distances (many pairs at once): the readable reference of `distance.py`.

Same conventions as `distance.py` (surface distance, negative when penetrating; witness points
on a and b; normal from b to a). Inputs broadcast over leading axes: (..., 3) points, (...)
radii. Used by the allowed-collision-matrix sampler (thousands of configurations at once) and
by the numpy reference of the collision rows.
"""

from __future__ import annotations

import numpy as np

EPS2 = 1e-24
GOLDEN_ITERATIONS = 64
_INVPHI = 0.6180339887498949


def _dot(a, b):
    return np.einsum("...i,...i->...", a, b)


def segment_segment_params(p1, q1, p2, q2):
    """(s, t) arrays of the closest points of segments p1-q1 and p2-q2 (Ericson 5.1.9; nearly
    parallel pairs: the closest of the four endpoint-to-segment pairs)."""
    d1 = q1 - p1
    d2 = q2 - p2
    r = p1 - p2
    a = _dot(d1, d1)
    e = _dot(d2, d2)
    f = _dot(d2, r)
    c = _dot(d1, r)
    b = _dot(d1, d2)
    with np.errstate(divide="ignore", invalid="ignore"):
        denom = a * e - b * b
        s = np.where(denom > 1e-14 * a * e, np.clip((b * f - c * e) / denom, 0.0, 1.0), 0.0)
        t = (b * s + f) / e
        s = np.where(t < 0.0, np.clip(-c / a, 0.0, 1.0), np.where(t > 1.0, np.clip((b - c) / a, 0.0, 1.0), s))
        t = np.clip(t, 0.0, 1.0)
        # (nearly) parallel: the closest endpoint-to-segment pair
        cand = [(np.zeros_like(a), np.clip(f / e, 0.0, 1.0)), (np.ones_like(a), np.clip((b + f) / e, 0.0, 1.0)),
                (np.clip(-c / a, 0.0, 1.0), np.zeros_like(a)), (np.clip((b - c) / a, 0.0, 1.0), np.ones_like(a))]
        gaps = np.stack([_dot(v, v) for v in (r + cs[..., None] * d1 - ct[..., None] * d2 for cs, ct in cand)])
        pick = np.argmin(np.nan_to_num(gaps, nan=np.inf), axis=0)
        par = ~(denom > 1e-14 * a * e)
        s = np.where(par, np.choose(pick, [cs for cs, _ in cand]), s)
        t = np.where(par, np.choose(pick, [ct for _, ct in cand]), t)
        # degenerate segments (points)
        a0 = a <= EPS2
        e0 = e <= EPS2
        s = np.where(a0, 0.0, np.where(e0, np.clip(-c / a, 0.0, 1.0), s))
        t = np.where(e0, 0.0, np.where(a0, np.clip(f / e, 0.0, 1.0), t))
    s = np.nan_to_num(s)
    t = np.nan_to_num(t)
    return s, t


def segment_segment(p1, q1, r1, p2, q2, r2):
    """(distance, witness a, witness b, normal b->a) of capsules p1-q1 (r1) and p2-q2 (r2)."""
    p1, q1, p2, q2 = (np.asarray(x, dtype=float) for x in (p1, q1, p2, q2))
    s, t = segment_segment_params(p1, q1, p2, q2)
    ca = p1 + s[..., None] * (q1 - p1)
    cb = p2 + t[..., None] * (q2 - p2)
    v = ca - cb
    L = np.linalg.norm(v, axis=-1)
    n = np.where(L[..., None] > 1e-12, v / np.maximum(L, 1e-300)[..., None], _fallback_normal(q1 - p1, q2 - p2))
    r1 = np.asarray(r1, dtype=float)
    r2 = np.asarray(r2, dtype=float)
    return L - r1 - r2, ca - r1[..., None] * n, cb + r2[..., None] * n, n


def _fallback_normal(d1, d2):
    n = np.cross(d1, d2)
    L = np.linalg.norm(n, axis=-1, keepdims=True)
    alt = np.cross(d1, np.where(np.abs(d1[..., :1]) < 0.9 * np.linalg.norm(d1, axis=-1, keepdims=True),
                                [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]))
    La = np.linalg.norm(alt, axis=-1, keepdims=True)
    z = np.broadcast_to([0.0, 0.0, 1.0], n.shape)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(L > 1e-12, n / L, np.where(La > 1e-12, alt / La, z))


def point_box(c, pose, half, r=0.0):
    """(distance, witness on the sphere, witness on the box, normal box->sphere) of spheres
    c (..., 3) with radius r and one box (`pose` 3x4 or 4x4, `half` extents)."""
    c = np.asarray(c, dtype=float)
    R = np.asarray(pose, dtype=float)[:3, :3]
    o = np.asarray(pose, dtype=float)[:3, 3]
    half = np.asarray(half, dtype=float)
    loc = (c - o) @ R
    k = np.clip(loc, -half, half)
    e = loc - k
    L = np.linalg.norm(e, axis=-1)
    gap = half - np.abs(loc)
    axis = np.argmin(gap, axis=-1)
    inside = L <= 1e-12
    sign = np.where(np.take_along_axis(loc, axis[..., None], -1)[..., 0] >= 0.0, 1.0, -1.0)
    n_in = np.zeros(loc.shape)
    np.put_along_axis(n_in, axis[..., None], sign[..., None], -1)
    k_in = loc.copy()
    np.put_along_axis(k_in, axis[..., None], (sign * half[axis])[..., None], -1)
    with np.errstate(divide="ignore", invalid="ignore"):
        n_loc = np.where(inside[..., None], n_in, e / np.maximum(L, 1e-300)[..., None])
    k = np.where(inside[..., None], k_in, k)
    sd = np.where(inside, -np.take_along_axis(gap, axis[..., None], -1)[..., 0], L)
    n = n_loc @ R.T
    pb = o + k @ R.T
    r = np.asarray(r, dtype=float)
    return sd - r, c - r[..., None] * n if r.ndim else c - r * n, pb, n


def segment_box(p, q, r, pose, half):
    """Capsules p-q (..., 3), radius r, against one box: golden-section search over t of the
    point's signed distance (a convex function of t), GOLDEN_ITERATIONS steps: the bracket
    shrinks to 0.618^64 ~ 4e-14 of the segment and the signed distance is 1-Lipschitz, so the
    error is below 4e-14 x the segment length. A different method from the compiled exact one."""
    p = np.asarray(p, dtype=float)
    q = np.asarray(q, dtype=float)
    shape = p.shape[:-1]
    lo = np.zeros(shape)
    hi = np.ones(shape)

    def f(t):
        return point_box(p + t[..., None] * (q - p), pose, half)[0]

    x1 = hi - _INVPHI * (hi - lo)
    x2 = lo + _INVPHI * (hi - lo)
    f1, f2 = f(x1), f(x2)
    for _ in range(GOLDEN_ITERATIONS):
        left = f1 <= f2
        hi = np.where(left, x2, hi)
        lo = np.where(left, lo, x1)
        nx1 = np.where(left, hi - _INVPHI * (hi - lo), x2)
        nx2 = np.where(left, x1, lo + _INVPHI * (hi - lo))
        nf = f(np.where(left, nx1, nx2))
        f1, f2 = np.where(left, nf, f2), np.where(left, f1, nf)
        x1, x2 = nx1, nx2
    t = 0.5 * (lo + hi)
    best = f(t)
    for te in (0.0, 1.0):
        fe = f(np.full(shape, te))
        t = np.where(fe < best, te, t)
        best = np.minimum(fe, best)
    return point_box(p + t[..., None] * (q - p), pose, half, r)
