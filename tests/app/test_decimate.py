"""Display copies of big meshes (geometry/decimate.py): welded before decimation, kept only when whole,
with their UVs and vertex colours.

Truths: the sphere's area 4 pi r^2 (closed form); a UV / colour that is a linear function of the
position, so the right value at every kept vertex is known from where it is; triangles that share
no edge cannot be merged without losing area."""

from __future__ import annotations

import numpy as np
import trimesh
from PIL import Image

from cinegen_app.geometry import decimate as D


def _soup(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    """The mesh with one vertex per triangle corner (as COLLADA files give them)."""
    v = np.asarray(mesh.vertices)[np.asarray(mesh.faces).reshape(-1)]
    return trimesh.Trimesh(v, np.arange(len(v)).reshape(-1, 3), process=False)


def test_an_unwelded_sphere_decimated_keeps_its_area():
    """Truth: 4 pi r^2. Decimated as it comes (no shared vertices) it falls apart; the display copy
    (welded first) keeps the area within 3 % at the budget."""
    r = 0.1
    soup = _soup(trimesh.creation.icosphere(subdivisions=5, radius=r))  # 20,480 triangles
    assert len(soup.vertices) == 3 * len(soup.faces)
    sphere = 4 * np.pi * r ** 2
    torn = D.decimate(soup, 2000, keep_border=False)  # no weld: what happened before
    copy = D.display_copy(soup, 2000)
    assert len(copy.faces) <= 2000
    assert abs(copy.area - sphere) < 0.03 * sphere
    assert torn.area < 0.9 * sphere  # the torn copy the weld avoids (so the test means something)


def test_triangles_that_share_nothing_are_shown_whole():
    """Truth: 500 separate triangles far apart cannot lose 90 % of their faces and keep 90 % of
    their area: no decimated copy passes, the display copy is the mesh itself."""
    rng = np.random.default_rng(3)
    centres = rng.uniform(-1, 1, (500, 1, 3))
    tri = np.array([[0, 0, 0], [0.01, 0, 0], [0, 0.01, 0]])
    v = (centres + tri).reshape(-1, 3)
    soup = trimesh.Trimesh(v, np.arange(len(v)).reshape(-1, 3), process=False)
    copy = D.display_copy(soup, 50)
    assert copy is soup or len(copy.faces) == len(soup.faces)


def _planar_uv(v: np.ndarray) -> np.ndarray:
    return np.column_stack([0.5 + 2.0 * v[:, 0], 0.5 + 2.0 * v[:, 1]])


def test_uvs_follow_the_kept_vertices_and_seams_stay_sealed():
    """Truth: the UV of every corner is a linear function of its position (with a seam: the
    -x half maps to a second copy of the chart shifted by 1 in u, as a texture atlas does). Each
    kept vertex's UV is that function at a vertex the collapses kept, so within how far a vertex
    moves; the seam vertices do not move at all, so the two halves still share their edge."""
    r = 0.2
    soup = _soup(trimesh.creation.icosphere(subdivisions=5, radius=r))
    corners = np.asarray(soup.vertices)
    uv = _planar_uv(corners)
    west = soup.triangles_center[:, 0] < 0  # faces of the second chart
    uv[np.repeat(west, 3), 0] += 1.0
    image = Image.new("RGB", (64, 64), (200, 40, 40))
    soup.visual = trimesh.visual.TextureVisuals(uv=uv, image=image)
    copy = D.display_copy(soup, 3000)
    assert isinstance(copy.visual, trimesh.visual.TextureVisuals)
    assert copy.visual.material.image is not None
    assert copy.visual.uv.shape == (len(copy.vertices), 2)
    assert len(copy.faces) < len(soup.faces) / 2
    got = np.asarray(copy.visual.uv)
    want = _planar_uv(np.asarray(copy.vertices))
    du = got[:, 0] - want[:, 0]
    on_west = np.abs(du - 1.0) < np.abs(du)  # which chart each vertex is in
    du[on_west] -= 1.0
    err = np.hypot(du, got[:, 1] - want[:, 1])
    # a vertex moves at most about an edge length (2 pi r / 160 ~ 8 mm: 0.016 in UV)
    assert np.median(err) < 0.01 and err.max() < 0.1
    # every face lies in one chart: no triangle spans the seam (which would smear the texture)
    chart = on_west[np.asarray(copy.faces)]
    assert (chart.all(axis=1) | ~chart.any(axis=1)).all()
    # the seam (corners shared by both charts) is still there, each point once per chart, unmoved,
    # with its exact UVs: the two sides stay sealed
    key = np.round(corners, 9)
    seam = {tuple(p) for p in key[np.repeat(west, 3)]} & {tuple(p) for p in key[~np.repeat(west, 3)]}
    assert len(seam) > 100
    kept = np.round(np.asarray(copy.vertices), 9)
    at_seam = np.array([tuple(p) in seam for p in kept])
    assert at_seam.sum() == 2 * len(seam)
    assert on_west[at_seam].sum() == len(seam)
    assert err[at_seam].max() < 1e-9
    assert abs(copy.area - 4 * np.pi * r ** 2) < 0.03 * 4 * np.pi * r ** 2


def test_vertex_colours_follow_the_kept_vertices():
    """Truth: the colour is a linear ramp in z; each kept vertex carries the ramp's value at a
    vertex the collapses kept (within a vertex's move)."""
    r = 0.2
    m = trimesh.creation.icosphere(subdivisions=5, radius=r)

    def ramp(v):
        red = np.clip(np.round(255 * (v[:, 2] + r) / (2 * r)), 0, 255)
        return np.column_stack([red, 255 - red, np.full(len(v), 60), np.full(len(v), 255)]).astype(np.uint8)

    m.visual = trimesh.visual.ColorVisuals(m, vertex_colors=ramp(np.asarray(m.vertices)))
    copy = D.display_copy(m, 2000)
    assert copy.visual.kind == "vertex" and len(copy.faces) <= 2000
    diff = np.abs(copy.visual.vertex_colors[:, 0].astype(int) - ramp(np.asarray(copy.vertices))[:, 0].astype(int))
    assert np.median(diff) <= 3 and diff.max() <= 20  # an edge is 1/80 of the ramp: ~3 levels
    assert D.textured(copy)


def test_a_big_texture_is_made_small_for_the_browser():
    """Truth: TEXTURE_PIXELS is the longest side; the aspect ratio is kept, the UVs untouched."""
    m = trimesh.creation.box()
    uv = np.asarray(m.vertices)[:, :2] + 0.5
    m.visual = trimesh.visual.TextureVisuals(uv=uv, image=Image.new("RGB", (2048, 1024), (10, 200, 10)))
    copy = D.display_copy(m, 1000)
    assert copy.visual.material.image.size == (D.TEXTURE_PIXELS, D.TEXTURE_PIXELS // 2)
    np.testing.assert_array_equal(copy.visual.uv, uv)
    assert m.visual.material.image.size == (2048, 1024)  # the original keeps its image
