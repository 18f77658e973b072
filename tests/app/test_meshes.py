"""Meshes: generated Kleinfinger geometry, graphics-file loading and colours.

Truths: trimesh's box (mm) for graphics-file loading; the link dimensions
(d, epsilon, r) and the capsule radius for the generated geometry's bounding boxes."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from cinegen_app.model import Frame, Link, Robot
from cinegen_app.geometry import meshes as M


def test_load_mesh_scales_stl(tmp_path):
    """Truth: trimesh's 10 x 20 x 30 mm box, written as STL and loaded with scale 0.001, has
    extents in metres (the NFF case is in test_nff.py)."""
    box = trimesh.creation.box(extents=[10, 20, 30])
    stl = tmp_path / "box.stl"
    box.export(stl)
    m2 = M.load_mesh(stl, 0.001)
    np.testing.assert_allclose(m2.extents, [0.01, 0.02, 0.03], atol=1e-9)


def _chain():
    # 1: revolute at the base; 2: child of 1 with d = 0.3 (common normal along x),
    # epsilon 0.1; 3: prismatic child of 2 with limits 0..0.2; 4: frame on 3
    r = Robot("t")
    r.links[1] = Link(1, 0, "revolute")
    r.links[2] = Link(2, 1, "revolute", epsilon=0.1, d=0.3, r=0.05)
    r.links[3] = Link(3, 2, "prismatic", alpha=np.pi / 2, limits=(0.0, 0.2))
    r.frames[4] = Frame(4, 3, r=0.05)
    return r


def test_generated_geometry_bounding_boxes_match_link_dimensions():
    """Truth: body of link 1 = capsules O -> (0,0,eps) -> (d,0,eps) of radius rad, so its
    bounds are [-rad, d+rad] x [-rad, rad] x [-rad, eps+rad]; link 2's revolute joint
    cylinder sits at z = -r with radius 1.5 rad; link 2 carries the rail of prismatic link 3
    along its axis (z3 = -y2 for alpha = 90 deg) over the stroke 0..0.2."""
    rob = _chain()
    rad = 0.01
    g1 = M.generated_geometry(rob, 1, rad)
    np.testing.assert_allclose(g1["body"].bounds, [[-rad, -rad, -rad], [0.3 + rad, rad, 0.1 + rad]], atol=2e-4)
    g2 = M.generated_geometry(rob, 2, rad)
    jb = g2["joint"].bounds
    np.testing.assert_allclose((jb[0][2] + jb[1][2]) / 2, -0.05, atol=1e-9)
    np.testing.assert_allclose(jb[1][:2], [1.5 * rad, 1.5 * rad], atol=2e-4)
    rail = g2["rail"].bounds
    np.testing.assert_allclose(rail[0][1], -0.2 - 0.6 * rad, atol=2e-4)
    np.testing.assert_allclose(rail[1][1], 0.6 * rad, atol=2e-4)
    g3 = M.generated_geometry(rob, 3, rad)
    assert g3["joint"] is not None  # the prismatic box
    np.testing.assert_allclose(g3["joint"].extents, [2.8 * rad, 2.8 * rad, 3.0 * rad], atol=1e-9)
    g0 = M.generated_geometry(rob, 0, rad)  # the base plate
    assert g0["joint"] is not None


def test_a_fixed_link_with_an_offset_along_z_is_drawn_whole():
    """Truth: the Kleinfinger transform ends with Tz(r), so a fixed link's own segment runs from
    (0, 0, -r) to its origin in its frame (a torso standing r above the base): its body spans
    z in [-r - rad, +1.1 rad] (the origin sphere is 1.1 rad)."""
    rob = Robot(name="t", links={1: Link(id=1, pred=0, joint="fixed", r=0.4),
                                 2: Link(id=2, pred=1, joint="revolute", d=0.2)})
    rad = 0.01
    b = M.generated_geometry(rob, 1, rad)["body"].bounds
    np.testing.assert_allclose([b[0][2], b[1][2]], [-0.4 - rad, 1.1 * rad], atol=3e-4)


def test_kk_transform_matches_the_product_of_elementary_transforms():
    """Truth: model.py's formula Rz(g) Tz(e) Rx(a) Tx(d) Rz(t) Tz(r), built with scipy."""
    from scipy.spatial.transform import Rotation as R

    def H(rot=None, t=(0, 0, 0)):
        T = np.eye(4)
        if rot is not None:
            T[:3, :3] = rot.as_matrix()
        T[:3, 3] = t
        return T

    g, e, a, d, t, r = 0.3, 0.1, -0.7, 0.25, 1.2, 0.05
    ref = (H(R.from_euler("z", g)) @ H(t=(0, 0, e)) @ H(R.from_euler("x", a)) @ H(t=(d, 0, 0))
           @ H(R.from_euler("z", t)) @ H(t=(0, 0, r)))
    np.testing.assert_allclose(M.kk_transform(g, e, a, d, t, r), ref, atol=1e-12)


def test_link_colors_from_model_or_palette():
    """Truth: the model colour wins; otherwise the palette cycles."""
    assert M.link_color(0, (1, 2, 3)) == (1, 2, 3)
    assert M.link_color(len(M.PALETTE)) == M.PALETTE[0]


def test_a_mesh_file_with_non_finite_vertices_is_refused(tmp_path):
    """Truth: "no NaN ever": a graphics file with a NaN or inf vertex would make the scene's
    bounds, the grid and the initial camera NaN; load_mesh must refuse it (the scene then
    draws generated geometry and notes the file)."""
    for bad in ("nan", "inf"):
        f = tmp_path / f"{bad}.nff"
        f.write_text(f"nff\nversion 2.0\nobj\n3\n0 0 0\n1 0 0\n0 1 {bad}\n1\n3 0 1 2\n")
        with pytest.raises(ValueError):
            M.load_mesh(f)
    ok = tmp_path / "ok.nff"
    ok.write_text("nff\nversion 2.0\nobj\n3\n0 0 0\n1 0 0\n0 1 0\n1\n3 0 1 2\n")
    assert np.isfinite(M.load_mesh(ok).vertices).all()
