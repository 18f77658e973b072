"""package:// and file:// resolution, missing meshes as warnings, visuals and collision shapes, display meshes."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from cinegen_app import load_robot
from cinegen_app.geometry import visuals as V
from cinegen_app.urdf.packages import find_package, resolve_uri

from .conftest import DATA, write

MESH_URDF = """<robot name="m">
  <link name="base">
    <visual><origin xyz="0.1 0 0" rpy="0 0 1.5707963267948966"/>
      <geometry><mesh filename="{uri}" scale="0.001 0.002 0.001"/></geometry></visual>
  </link>
</robot>"""


def cube_stl(path):
    path.parent.mkdir(parents=True, exist_ok=True)
    trimesh.creation.box(extents=(100.0, 100.0, 100.0)).export(path)  # mm
    return path


def test_package_found_by_folder_name_and_package_xml(tmp_path, monkeypatch):
    monkeypatch.delenv("ROS_PACKAGE_PATH", raising=False)
    cube_stl(tmp_path / "ws" / "my_robot" / "meshes" / "cube.stl")
    urdf_dir = tmp_path / "ws" / "my_robot" / "urdf"
    urdf_dir.mkdir()
    assert find_package("my_robot", urdf_dir) == (tmp_path / "ws" / "my_robot")
    # a package whose folder is named differently, found through its package.xml
    other = tmp_path / "src" / "checkout"
    cube_stl(other / "meshes" / "cube.stl")
    (other / "package.xml").write_text("<package><name>renamed_pkg</name></package>")
    path, why = resolve_uri("package://renamed_pkg/meshes/cube.stl", other / "urdf")
    assert why is None and path == other / "meshes" / "cube.stl"
    assert find_package("renamed_pkg", tmp_path / "elsewhere") is None
    monkeypatch.setenv("ROS_PACKAGE_PATH", str(tmp_path / "src"))
    assert find_package("renamed_pkg", tmp_path / "elsewhere") == other


def test_file_uri_and_relative_paths(tmp_path):
    stl = cube_stl(tmp_path / "m" / "cube.stl")
    assert resolve_uri(f"file://{stl}", tmp_path)[0] == stl
    assert resolve_uri("m/cube.stl", tmp_path)[0] == stl
    assert resolve_uri("http://example.com/x.stl", tmp_path)[0] is None


def test_missing_mesh_is_a_warning_naming_file_and_link(tmp_path):
    doc = load_robot(write(tmp_path, MESH_URDF.format(uri="package://nowhere_pkg/a.stl")))
    assert doc.robots["m"].base.visuals == []
    assert any("link 'base'" in w and "nowhere_pkg" in w for w in doc.warnings)
    doc = load_robot(write(tmp_path, MESH_URDF.format(uri="meshes/gone.stl")))
    assert any("link 'base'" in w and "gone.stl" in w and "not found" in w for w in doc.warnings)


def test_mesh_visual_with_origin_and_scale(tmp_path):
    cube_stl(tmp_path / "meshes" / "cube.stl")
    doc = load_robot(write(tmp_path, MESH_URDF.format(uri="meshes/cube.stl")))
    (v,) = doc.robots["m"].base.visuals
    assert v.scale == (0.001, 0.002, 0.001) and v.filename == (tmp_path / "meshes" / "cube.stl").resolve()
    (part,) = V.visual_parts(v)
    # 0.1 x 0.2 x 0.1 m box, turned 90 deg about z, centred at x = 0.1
    np.testing.assert_allclose(part.mesh.bounds, [[0.0, -0.05, -0.05], [0.2, 0.05, 0.05]], atol=1e-12)


def test_primitives_materials_and_collision_shapes():
    robot = load_robot(DATA / "shapes.urdf").robots["shapes"]
    (box,) = robot.base.visuals
    assert box.kind == "box" and box.color == (0, 128, 128)  # robot-level material by name
    (part,) = V.visual_parts(box)
    np.testing.assert_allclose(part.mesh.bounds, [[-0.1, -0.1, 0.0], [0.1, 0.1, 0.1]], atol=1e-12)
    cyl = next(n for n in robot.frames.values() if n.name == "a").visuals[0]
    assert cyl.kind == "cylinder" and cyl.color == (255, 0, 0) and cyl.opacity == 0.5
    k = next(n for n in robot.links.values() if n.node_name == "k")
    capsule, sphere = k.collision
    assert sphere.kind == "sphere" and sphere.radius == 0.05
    # the capsule covers every corner of the box it stands for
    from scipy.spatial.transform import Rotation
    R = Rotation.from_euler("xyz", (0.3, 0, 0)).as_matrix()
    h = np.array([0.01, 0.02, 0.15])
    corners = np.array([[a, b, c] for a in (-1, 1) for b in (-1, 1) for c in (-1, 1)]) * h @ R.T + [0, 0, 0.1]
    p1, p2 = np.array(capsule.p1), np.array(capsule.p2)
    t = np.clip((corners - p1) @ (p2 - p1) / ((p2 - p1) @ (p2 - p1)), 0, 1)
    dist = np.linalg.norm(corners - (p1 + t[:, None] * (p2 - p1)), axis=1)
    assert dist.max() <= capsule.radius + 1e-12
    assert capsule.radius < 0.03  # along the long side, not a bounding sphere


def test_panda_dae_visuals_load_with_colours_within_budget(erd):
    robot = load_robot(erd / "panda_description/urdf/panda.urdf").robots["panda"]
    v = robot.base.visuals[0]
    assert v.filename.suffix == ".dae" and v.filename.is_file()
    parts = V.visual_parts(v, budget=2000)
    assert len(parts) > 1 and all(p.color is not None for p in parts)
    assert sum(len(p.mesh.faces) for p in parts) <= 2000 + 64 * len(parts)
    full = sum(len(p.original.faces) for p in parts)
    assert full > 10000  # the original is kept
    np.testing.assert_allclose(np.vstack([p.mesh.bounds for p in parts]).min(axis=0),
                               np.vstack([p.original.bounds for p in parts]).min(axis=0), atol=5e-3)


def test_unreadable_mesh_gives_no_parts(tmp_path):
    bad = tmp_path / "bad.stl"
    bad.write_bytes(b"not a mesh at all")
    from cinegen_app.model import Visual
    assert V.visual_parts(Visual(kind="mesh", filename=bad)) == []
    assert V.visual_parts(Visual(kind="mesh", filename=tmp_path / "none.obj")) == []


def test_simplification_library_is_available():
    import fast_simplification  # noqa: F401  (a dependency: its absence is a failure)
    m = trimesh.creation.icosphere(subdivisions=5)
    assert len(V._simplify(m, 1000).faces) <= 1000
