"""Compiled closed-form distances with closest points: segment-segment, segment-point, point-box, segment-box.

Every robot shape is a swept sphere: a segment p-q with a radius (a sphere is a segment whose
ends coincide), so capsule-capsule, capsule-sphere and sphere-sphere all reduce to
`segment_segment`. Obstacle boxes use `point_box` (a sphere) and `segment_box` (a capsule), both exact.

Sign convention (every function): the returned distance is between the two surfaces, negative
when they penetrate; `out[0:3]` is the witness point on the first body's surface (a), `out[3:6]`
the one on the second (b), `out[6:9]` the unit normal pointing from b towards a, so that
d(distance)/dt = n . (velocity of a's point - velocity of b's point).

All functions are `@numba.njit(cache=True)` over plain float64 arrays, callable from other
compiled kernels; `func.py_func` is the same code as plain Python.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

#: Squared lengths below this are degenerate (a segment that is a point), m^2.
EPS2 = 1e-24


@njit(cache=True)
def _clamp01(x):
    if x < 0.0:
        return 0.0
    if x > 1.0:
        return 1.0
    return x


@njit(cache=True)
def segment_point_param(p, q, c):
    """Parameter t in [0, 1] of the point of segment p-q closest to c."""
    dx = q[0] - p[0]
    dy = q[1] - p[1]
    dz = q[2] - p[2]
    L2 = dx * dx + dy * dy + dz * dz
    if L2 <= EPS2:
        return 0.0
    return _clamp01(((c[0] - p[0]) * dx + (c[1] - p[1]) * dy + (c[2] - p[2]) * dz) / L2)


@njit(cache=True)
def _gap2(rx, ry, rz, d1x, d1y, d1z, d2x, d2y, d2z, s, t):
    """Squared distance of p1 + s d1 and p2 + t d2 (r = p1 - p2)."""
    x = rx + s * d1x - t * d2x
    y = ry + s * d1y - t * d2y
    z = rz + s * d1z - t * d2z
    return x * x + y * y + z * z


@njit(cache=True)
def segment_segment_params(p1, q1, p2, q2):
    """(s, t) of the closest points p1 + s (q1 - p1), p2 + t (q2 - p2) of two segments.

    Ericson, Real-Time Collision Detection (2005), section 5.1.9. (Nearly) parallel segments,
    where that solve is ill-conditioned, take the closest of the four endpoint-to-segment pairs
    (exact for parallel segments and for segments touching at an endpoint)."""
    d1x = q1[0] - p1[0]
    d1y = q1[1] - p1[1]
    d1z = q1[2] - p1[2]
    d2x = q2[0] - p2[0]
    d2y = q2[1] - p2[1]
    d2z = q2[2] - p2[2]
    rx = p1[0] - p2[0]
    ry = p1[1] - p2[1]
    rz = p1[2] - p2[2]
    a = d1x * d1x + d1y * d1y + d1z * d1z
    e = d2x * d2x + d2y * d2y + d2z * d2z
    f = d2x * rx + d2y * ry + d2z * rz
    if a <= EPS2 and e <= EPS2:
        return 0.0, 0.0
    if a <= EPS2:
        return 0.0, _clamp01(f / e)
    c = d1x * rx + d1y * ry + d1z * rz
    if e <= EPS2:
        return _clamp01(-c / a), 0.0
    b = d1x * d2x + d1y * d2y + d1z * d2z
    denom = a * e - b * b
    if denom <= 1e-14 * a * e:
        best_s, best_t = 0.0, _clamp01(f / e)
        best = _gap2(rx, ry, rz, d1x, d1y, d1z, d2x, d2y, d2z, best_s, best_t)
        for k in range(3):
            if k == 0:
                s, t = 1.0, _clamp01((b + f) / e)
            elif k == 1:
                s, t = _clamp01(-c / a), 0.0
            else:
                s, t = _clamp01((b - c) / a), 1.0
            g = _gap2(rx, ry, rz, d1x, d1y, d1z, d2x, d2y, d2z, s, t)
            if g < best:
                best, best_s, best_t = g, s, t
        return best_s, best_t
    s = _clamp01((b * f - c * e) / denom)
    t = (b * s + f) / e
    if t < 0.0:
        t = 0.0
        s = _clamp01(-c / a)
    elif t > 1.0:
        t = 1.0
        s = _clamp01((b - c) / a)
    return s, t


@njit(cache=True, inline="always")  # compiled into its one caller
def _any_normal(d1x, d1y, d1z, d2x, d2y, d2z, out):
    """A unit normal for touching centres: perpendicular to both directions when possible."""
    nx = d1y * d2z - d1z * d2y
    ny = d1z * d2x - d1x * d2z
    nz = d1x * d2y - d1y * d2x
    L = math.sqrt(nx * nx + ny * ny + nz * nz)
    if L < 1e-12:  # parallel or degenerate: perpendicular to d1, else z
        L1 = math.sqrt(d1x * d1x + d1y * d1y + d1z * d1z + 1e-300)
        ax, ay, az = (1.0, 0.0, 0.0) if abs(d1x) < 0.9 * L1 else (0.0, 1.0, 0.0)
        nx = d1y * az - d1z * ay
        ny = d1z * ax - d1x * az
        nz = d1x * ay - d1y * ax
        L = math.sqrt(nx * nx + ny * ny + nz * nz)
        if L < 1e-12:
            nx, ny, nz, L = 0.0, 0.0, 1.0, 1.0
    out[6] = nx / L
    out[7] = ny / L
    out[8] = nz / L


@njit(cache=True)
def segment_segment(p1, q1, r1, p2, q2, r2, out):
    """Signed surface distance of capsule (p1-q1, radius r1) and capsule (p2-q2, r2); out[9]
    = witness on a, witness on b, normal b -> a. Spheres are segments with p = q."""
    s, t = segment_segment_params(p1, q1, p2, q2)
    ax = p1[0] + s * (q1[0] - p1[0])
    ay = p1[1] + s * (q1[1] - p1[1])
    az = p1[2] + s * (q1[2] - p1[2])
    bx = p2[0] + t * (q2[0] - p2[0])
    by = p2[1] + t * (q2[1] - p2[1])
    bz = p2[2] + t * (q2[2] - p2[2])
    dx = ax - bx
    dy = ay - by
    dz = az - bz
    L = math.sqrt(dx * dx + dy * dy + dz * dz)
    if L > 1e-12:
        out[6] = dx / L
        out[7] = dy / L
        out[8] = dz / L
    else:
        _any_normal(q1[0] - p1[0], q1[1] - p1[1], q1[2] - p1[2],
                    q2[0] - p2[0], q2[1] - p2[1], q2[2] - p2[2], out)
    out[0] = ax - r1 * out[6]
    out[1] = ay - r1 * out[7]
    out[2] = az - r1 * out[8]
    out[3] = bx + r2 * out[6]
    out[4] = by + r2 * out[7]
    out[5] = bz + r2 * out[8]
    return L - r1 - r2


@njit(cache=True)
def segment_point(p, q, r1, c, r2, out):
    """Signed surface distance of capsule (p-q, r1) and sphere (c, r2); out as `segment_segment`."""
    return segment_segment(p, q, r1, c, c, r2, out)


@njit(cache=True)
def point_box(c, pose, half, r, out):
    """Signed surface distance of sphere (c, r) and a box: `pose` (3, 4) places the box centre
    and axes (columns) in the same frame as c, `half` its half extents. Inside the box the
    distance is minus the depth to the nearest face and the normal that face's outward axis."""
    # c in box coordinates
    vx = c[0] - pose[0, 3]
    vy = c[1] - pose[1, 3]
    vz = c[2] - pose[2, 3]
    l0 = pose[0, 0] * vx + pose[1, 0] * vy + pose[2, 0] * vz
    l1 = pose[0, 1] * vx + pose[1, 1] * vy + pose[2, 1] * vz
    l2 = pose[0, 2] * vx + pose[1, 2] * vy + pose[2, 2] * vz
    k0 = min(max(l0, -half[0]), half[0])
    k1 = min(max(l1, -half[1]), half[1])
    k2 = min(max(l2, -half[2]), half[2])
    e0 = l0 - k0
    e1 = l1 - k1
    e2 = l2 - k2
    L = math.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
    if L > 1e-12:
        n0 = e0 / L
        n1 = e1 / L
        n2 = e2 / L
        sd = L
    else:  # inside (or on the surface): the face of least depth
        g0 = half[0] - abs(l0)
        g1 = half[1] - abs(l1)
        g2 = half[2] - abs(l2)
        n0 = 0.0
        n1 = 0.0
        n2 = 0.0
        if g0 <= g1 and g0 <= g2:
            n0 = 1.0 if l0 >= 0.0 else -1.0
            k0 = n0 * half[0]
            sd = -g0
        elif g1 <= g2:
            n1 = 1.0 if l1 >= 0.0 else -1.0
            k1 = n1 * half[1]
            sd = -g1
        else:
            n2 = 1.0 if l2 >= 0.0 else -1.0
            k2 = n2 * half[2]
            sd = -g2
    for a in range(3):
        out[6 + a] = pose[a, 0] * n0 + pose[a, 1] * n1 + pose[a, 2] * n2
        out[3 + a] = pose[a, 3] + pose[a, 0] * k0 + pose[a, 1] * k1 + pose[a, 2] * k2
        out[a] = c[a] - r * out[6 + a]
    return sd - r


@njit(cache=True)
def segment_box(p, q, r, pose, half, out):
    """Signed surface distance of capsule (p-q, r) and a box (`point_box`'s `pose`, `half`), exact.

    In box coordinates the segment is P + t D, t in [0, 1]. Outside the box the squared
    distance is sum_a max(0, |P_a + t D_a| - h_a)^2: a convex piecewise quadratic in t whose
    pieces change where P_a + t D_a = +-h_a (at most 6 breakpoints); each piece is minimised in
    closed form. If that minimum is zero the segment enters the box and the signed distance is
    max_a(|P_a + t D_a| - h_a), a convex piecewise-linear function: its minimum is at an end or
    where two of its six lines cross (15 candidates). Hand-written: no library gives the
    signed distance with witness points inside a compiled kernel."""
    vx = p[0] - pose[0, 3]
    vy = p[1] - pose[1, 3]
    vz = p[2] - pose[2, 3]
    wx = q[0] - p[0]
    wy = q[1] - p[1]
    wz = q[2] - p[2]
    P0 = out[0:3]  # out is scratch until the final point_box writes the result
    D = out[3:6]
    for a in range(3):
        P0[a] = pose[0, a] * vx + pose[1, a] * vy + pose[2, a] * vz
        D[a] = pose[0, a] * wx + pose[1, a] * wy + pose[2, a] * wz
    ts = np.empty(8)
    nt = 2
    ts[0] = 0.0
    ts[1] = 1.0
    for a in range(3):
        if D[a] != 0.0:
            for sgn in (-1.0, 1.0):
                t = (sgn * half[a] - P0[a]) / D[a]
                if 0.0 < t < 1.0:
                    ts[nt] = t
                    nt += 1
    for i in range(1, nt):  # insertion sort of at most 8 values
        x = ts[i]
        j = i - 1
        while j >= 0 and ts[j] > x:
            ts[j + 1] = ts[j]
            j -= 1
        ts[j + 1] = x
    tsort = ts
    best_t = 0.0
    best_g = np.inf
    for k in range(nt - 1):
        t0 = tsort[k]
        t1 = tsort[k + 1]
        tm = 0.5 * (t0 + t1)
        a2 = 0.0
        a1 = 0.0
        for a in range(3):
            x = P0[a] + tm * D[a]
            if x > half[a]:
                al = P0[a] - half[a]
                be = D[a]
            elif x < -half[a]:
                al = -half[a] - P0[a]
                be = -D[a]
            else:
                continue
            a2 += be * be
            a1 += 2.0 * al * be
        tc = t0
        if a2 > 0.0:
            tc = min(max(-a1 / (2.0 * a2), t0), t1)
        for t in (t0, tc, t1):
            g = 0.0
            for a in range(3):
                e = abs(P0[a] + t * D[a]) - half[a]
                if e > 0.0:
                    g += e * e
            if g < best_g:
                best_g = g
                best_t = t
    if best_g <= 1e-24:  # the segment reaches the box: deepest point of a max of six lines
        best_s = np.inf
        for i in range(6):
            ai = i % 3
            si = 1.0 if i < 3 else -1.0
            ci = si * P0[ai] - half[ai]
            di = si * D[ai]
            for j in range(i, 6):
                aj = j % 3
                sj = 1.0 if j < 3 else -1.0
                cj = sj * P0[aj] - half[aj]
                dj = sj * D[aj]
                if j == i:
                    cand0 = 0.0
                    cand1 = 1.0
                elif di != dj:
                    cand0 = (cj - ci) / (di - dj)
                    cand1 = cand0
                    if not (0.0 < cand0 < 1.0):
                        continue
                else:
                    continue
                for t in (cand0, cand1):
                    sv = -np.inf
                    for a in range(3):
                        e = abs(P0[a] + t * D[a]) - half[a]
                        if e > sv:
                            sv = e
                    if sv < best_s:
                        best_s = sv
                        best_t = t
    c = ts[0:3]
    for a in range(3):
        c[a] = p[a] + best_t * (q[a] - p[a])
    return point_box(c, pose, half, r, out)
