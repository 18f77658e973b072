"""Compiled distances vs brute-force sampling (segments, capsules) and trimesh (boxes)."""

from __future__ import annotations

import numpy as np
import trimesh
from hypothesis import given, settings
from hypothesis import strategies as st

from cinegen_app.collision import distance as D
from cinegen_app.collision import reference as R

coord = st.floats(-1.0, 1.0, allow_nan=False)
point = st.tuples(coord, coord, coord).map(np.array)
radius = st.floats(0.0, 0.3)


@st.composite
def segment_pairs(draw):
    """Random, parallel, crossing, touching-endpoint and degenerate (point) segment pairs."""
    mode = draw(st.sampled_from(["random", "parallel", "crossing", "endpoint", "point"]))
    p1, q1 = draw(point), draw(point)
    p2, q2 = draw(point), draw(point)
    if mode == "parallel":
        off = draw(point)
        k = draw(st.floats(-1.5, 1.5))
        p2, q2 = p1 + off, p1 + off + k * (q1 - p1)
    elif mode == "crossing":
        s = draw(st.floats(0.0, 1.0))
        x = p1 + s * (q1 - p1)
        t = draw(st.floats(0.0, 1.0))
        p2 = x - t * (q2 - p2)
        q2 = p2 + (q2 - draw(point))
        q2 = x + (x - p2) if np.linalg.norm(x - p2) > 1e-6 else q2
    elif mode == "endpoint":
        p2 = q1.copy()
    elif mode == "point":
        q2 = p2.copy()
    return p1, q1, p2, q2


def brute_segment_distance(p1, q1, p2, q2, k=401):
    s = np.linspace(0.0, 1.0, k)
    A = p1 + s[:, None] * (q1 - p1)
    B = p2 + s[:, None] * (q2 - p2)
    return float(np.min(np.linalg.norm(A[:, None] - B[None], axis=-1)))


@settings(max_examples=200, deadline=None)
@given(segment_pairs(), radius, radius)
def test_capsule_capsule_vs_brute_force(seg, r1, r2):
    p1, q1, p2, q2 = seg
    out = np.zeros(9)
    d = D.segment_segment(p1, q1, r1, p2, q2, r2, out)
    brute = brute_segment_distance(p1, q1, p2, q2) - r1 - r2
    grid = (np.linalg.norm(q1 - p1) + np.linalg.norm(q2 - p2)) / 800.0
    assert brute - grid - 1e-9 <= d <= brute + 1e-9
    pa, pb, n = out[:3], out[3:6], out[6:]
    assert abs(np.linalg.norm(n) - 1.0) < 1e-9
    assert np.allclose(pa - pb, d * n, atol=1e-9)  # witnesses realise the distance
    # the axis points behind the witnesses lie on their segments
    ca, cb = pa + r1 * n, pb - r2 * n
    for c, p, q in ((ca, p1, q1), (cb, p2, q2)):
        t = D.segment_point_param(p, q, c)
        assert np.linalg.norm(p + t * (q - p) - c) < 1e-9
    # numpy reference (vectorised) agrees
    dr, par, pbr, nr = R.segment_segment(p1, q1, r1, p2, q2, r2)
    assert abs(float(dr) - d) < 1e-9


def test_crossing_segments_penetrate_by_both_radii():
    out = np.zeros(9)
    d = D.segment_segment(np.array([-1.0, 0, 0]), np.array([1.0, 0, 0]), 0.1,
                          np.array([0, -1.0, 0]), np.array([0, 1.0, 0]), 0.2, out)
    assert abs(d + 0.3) < 1e-12
    assert abs(out[8]) == 1.0  # normal perpendicular to both segments


def test_segment_point_is_sphere_distance():
    out = np.zeros(9)
    d = D.segment_point(np.zeros(3), np.array([1.0, 0, 0]), 0.1, np.array([0.5, 0.3, 0.4]), 0.05, out)
    assert abs(d - (0.5 - 0.15)) < 1e-12


box_half = st.tuples(*[st.floats(0.02, 0.5)] * 3).map(np.array)
angles = st.tuples(*[st.floats(-3.1, 3.1)] * 3)


def _box(half, rpy, centre):
    from cinegen_app.rotations import rpy_to_matrix
    pose = np.zeros((3, 4))
    pose[:, :3] = rpy_to_matrix(rpy)
    pose[:, 3] = centre
    T = np.eye(4)
    T[:3] = pose
    mesh = trimesh.creation.box(extents=2 * half, transform=T)
    return pose, mesh


def _sd(mesh, pts):
    """Signed distance, negative inside (trimesh's is positive inside)."""
    return -trimesh.proximity.signed_distance(mesh, np.atleast_2d(pts))


@settings(max_examples=60, deadline=None)
@given(box_half, angles, point, point, point, radius)
def test_capsule_box_vs_brute_force(half, rpy, centre, p, q, r):
    pose, mesh = _box(half, rpy, centre * 0.3)
    out = np.zeros(9)
    d = D.segment_box(p, q, r, pose, half, out)
    t = np.linspace(0.0, 1.0, 1001)
    brute = float(np.min(_sd(mesh, p + t[:, None] * (q - p)))) - r
    L = np.linalg.norm(q - p)
    # sampling misses up to L / 2000; trimesh's signed distance carries ~1e-7 m of round-off (a
    # segment 18.75 mm deep in an axis-aligned box: trimesh -18.7502 mm); the exact reference
    # below is held to 1e-9
    assert brute - L / 2000.0 - 1e-6 <= d <= brute + 1e-6
    pa, pb, n = out[:3], out[3:6], out[6:]
    assert abs(float(_sd(mesh, pb)[0])) < 1e-6  # the box witness is on the box surface (trimesh round-off)
    assert np.allclose(pa - pb, d * n, atol=1e-7)
    dr = R.segment_box(p, q, r, pose, half)[0]
    assert abs(float(dr) - d) < 1e-9


@settings(max_examples=100, deadline=None)
@given(box_half, angles, point, radius)
def test_sphere_box_vs_trimesh(half, rpy, c, r):
    pose, mesh = _box(half, rpy, np.zeros(3))
    out = np.zeros(9)
    d = D.point_box(c, pose, half, r, out)
    # trimesh's closest-point query carries ~1e-7 m of round-off on rotated boxes; the exact
    # reference below is held to 1e-9
    assert abs(d - (float(_sd(mesh, c)[0]) - r)) < 1e-6
    assert np.allclose(out[:3] - out[3:6], d * out[6:], atol=1e-9)
    dr = R.point_box(c, pose, half, r)[0]
    assert abs(float(dr) - d) < 1e-9
