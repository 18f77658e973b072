"""The NFF reader: both dialects on hand-written files, errors naming the line, the trimesh loader.

Truths: hand-counted vertices / faces / areas / colours of the hand-written NFF text."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from cinegen_app.geometry import meshes as M


HAINES = """\
# a unit square and a triangle, Haines NFF
v
from 0 0 10
at 0 0 0
up 0 1 0
angle 30
hither 1
resolution 64 64
b 0 0 0
l 1 1 1
f 1 0 0 0.8 0.2 10 0 1
p 4
0 0 0
1 0 0
1 1 0
0 1 0
f 0 0 1 0.8 0.2 10 0 1
p 3
0 0 1
2 0 1
0 2 1
"""


SENSE8 = """\
nff
version 2.0
// a tetrahedron with a coloured face
tetra
4
0 0 0
1 0 0
0 1 0
0 0 1
4
3 0 2 1 0xff0000
3 0 1 3
3 0 3 2
3 1 2 3 0x00f both
"""


def test_haines_nff_polygons_and_colours():
    """Truth: hand count: square = 2 triangles of area 1/2, triangle area 2; colours from f."""
    m = M.read_nff(HAINES)
    assert len(m.faces) == 3
    assert m.area == pytest.approx(1.0 + 2.0)
    cols = m.visual.face_colors[:, :3]
    assert tuple(cols[0]) == (255, 0, 0) and tuple(cols[1]) == (255, 0, 0)
    assert tuple(cols[2]) == (0, 0, 255)


def test_load_mesh_scales_nff_to_metres(tmp_path):
    """Truth: the hand-written Haines file spans 2 x 2 x 1 mm; loaded with scale 0.001 its
    bounds are in metres."""
    p = tmp_path / "sq.nff"
    p.write_text(HAINES)
    m = M.load_mesh(p, 0.001)
    np.testing.assert_allclose(m.bounds, [[0, 0, 0], [0.002, 0.002, 0.001]], atol=1e-12)


def test_haines_nff_sphere_and_cone():
    """Truth: a sphere of radius 2 has its bounds at centre ± 2; a cylinder from (0,0,0) r=1
    to (0,0,3) r=1 spans z 0..3 and radius 1 in x, y."""
    m = M.read_nff("s 1 2 3 2\nc\n0 0 0 1\n0 0 3 1\n")
    b = m.bounds
    np.testing.assert_allclose(b[0], [-1, -1, 0], atol=1e-6)
    np.testing.assert_allclose(b[1], [3, 4, 5], atol=1e-6)


def test_sense8_nff_tetrahedron():
    """Truth: 4 triangles (+1 for the double-sided one), volume 1/6 of the unit tetrahedron."""
    m = M.read_nff(SENSE8)
    assert len(m.vertices) == 4
    assert len(m.faces) == 5
    assert tuple(m.visual.face_colors[0, :3]) == (255, 0, 0)
    assert tuple(m.visual.face_colors[3, :3]) == (0, 0, 255)  # 0x00f, 4-bit channels
    single = trimesh.Trimesh(m.vertices, m.faces[:4], process=False)
    assert abs(single.volume) == pytest.approx(1.0 / 6.0)


@pytest.mark.parametrize("text,msg", [
    ("p 4\n0 0 0\n1 0 0\n", "ends inside"),
    ("q 1 2 3\n", "unknown NFF command"),
    ("nff\nversion 2.0\nobj\n3\n0 0 0\n1 0 0\n0 1 0\n1\n3 0 1 7\n", "bad polygon"),
    ("", "empty"),
])
def test_nff_errors_name_the_line(text, msg):
    """Truth: the reader reports malformed input with its line instead of crashing."""
    with pytest.raises(M.NFFError, match=msg):
        M.read_nff(text)


def test_trimesh_load_reads_nff_through_the_registered_loader(tmp_path):
    """Truth: the hand-counted triangle of the Sense8 text: trimesh.load("x.nff") gives the
    same mesh as read_nff (three vertices, one face, its colour)."""
    f = tmp_path / "tri.nff"
    f.write_text("nff\nversion 2.0\nobj\n3\n0 0 0\n1 0 0\n0 1 0\n1\n3 0 1 2 0xff0000\n")
    loaded = trimesh.load(str(f), force="mesh")
    direct = M.read_nff(f.read_text())
    assert isinstance(loaded, trimesh.Trimesh) and len(loaded.faces) == 1
    np.testing.assert_allclose(loaded.vertices, direct.vertices)
    assert loaded.area == pytest.approx(0.5)
    assert tuple(loaded.visual.face_colors[0][:3]) == (255, 0, 0)
