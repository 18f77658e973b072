"""URDF and xacro robots in the app: sources load through load_robot, Visuals are drawn under their
nodes, a missing or unreadable mesh is a warning in the GUI while the robot still loads.

Truths: the URDF text written here (which link has which visual, a box of known size at a known
origin), viser's own handles (what was added, what is visible), and the shown GUI text."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
import viser

from urdf_helpers import missing_robot_data

from cinegen_app.scene.app import App, Source
from cinegen_app.commands.serve import file_source

ARM = """<robot name="arm">
  <link name="base"><visual><geometry><box size="0.2 0.2 0.05"/></geometry>
    <material name="grey"><color rgba="0.5 0.5 0.5 1"/></material></visual></link>
  <link name="upper"><visual><origin xyz="0 0 ${reach/2}"/>
    <geometry><mesh filename="meshes/upper.stl"/></geometry></visual></link>
  <link name="fore"><visual><geometry><mesh filename="meshes/gone.stl"/></geometry></visual></link>
  <link name="hand"><visual><geometry><mesh filename="meshes/broken.stl"/></geometry></visual></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="upper"/><origin xyz="0 0 0.05"/>
    <axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
  <joint name="j2" type="revolute"><parent link="upper"/><child link="fore"/><origin xyz="0 0 ${reach}"/>
    <axis xyz="0 1 0"/><limit lower="-2" upper="2" effort="1" velocity="1"/></joint>
  <joint name="j3" type="fixed"><parent link="fore"/><child link="hand"/><origin xyz="0 0 0.2"/></joint>
</robot>
"""


def write_arm(tmp_path, reach: float = 0.3):
    (tmp_path / "meshes").mkdir()
    trimesh.creation.box(extents=(0.04, 0.04, 0.3)).export(tmp_path / "meshes" / "upper.stl")
    (tmp_path / "meshes" / "broken.stl").write_text("solid nothing\nthis is not an STL file\n")
    urdf = tmp_path / "arm.urdf"
    urdf.write_text(ARM.replace("${reach/2}", str(reach / 2)).replace("${reach}", str(reach)))
    xacro = tmp_path / "arm.xacro"
    xacro.write_text(ARM.replace('<robot name="arm">', '<robot name="arm" xmlns:xacro="http://www.ros.org/wiki/xacro">\n'
                                 '  <xacro:arg name="reach" default="0.3"/>\n  <xacro:property name="reach" value="$(arg reach)"/>'))
    return urdf, xacro


@pytest.fixture
def server():
    s = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    yield s
    s.stop()


def node_ids(robot) -> dict[str, int]:
    from cinegen_app.urdf import node_names
    return node_names(robot)


def test_urdf_visuals_drawn_missing_and_broken_meshes_are_warnings(tmp_path, server):
    urdf, _ = write_arm(tmp_path)
    app = App(server, [Source("arm.urdf", urdf)], rate=200, watch=False)
    try:
        (r,) = app.robots
        ids = node_ids(r.robot)
        view = r.view
        # the base box (its URDF colour) and the upper arm's STL are drawn; their generated geometry is hidden
        for link, colour in (("base", (128, 128, 128)), ("upper", None)):
            nid = ids[link]
            (h,) = view.mesh_nodes[nid]
            assert h.name == f"{view.node_name(nid)}/visual/0"
            if colour is not None:
                assert tuple(int(c) for c in h.color) == colour
            assert all(not g.visible for g in view.geom_nodes[nid])
        # the box is 0.2 x 0.2 x 0.05 m around the base origin; the STL is 0.3 m long, lifted by reach/2
        box = view.file_meshes[ids["base"]][0][3]
        np.testing.assert_allclose(box.bounds, [[-0.1, -0.1, -0.025], [0.1, 0.1, 0.025]], atol=1e-12)
        stl = view.file_meshes[ids["upper"]][0][3]
        np.testing.assert_allclose(stl.bounds[:, 2], [0.0, 0.3], atol=1e-6)  # STL: float32
        # the missing and the unreadable mesh: no mesh, generated geometry shown, both named in the GUI
        for link in ("fore", "hand"):
            assert view.mesh_nodes[ids[link]] == []
        assert any(g.visible for g in view.geom_nodes[ids["fore"]])
        text = app.panels.controls.error.content
        assert app.panels.controls.error.visible and "Warnings" in text
        assert "gone.stl" in text and "'fore'" in text
        assert "broken.stl" in text and "hand" in text
        assert r.engine.running
    finally:
        app.close()


def test_xacro_source_with_arguments_and_live_reload(tmp_path, server):
    """A xacro file with `reach:=0.5`: the elbow (link fore) is 0.5 m above the shoulder; the file
    changed on disk reloads through the same path (the source keeps its arguments)."""
    _, xacro = write_arm(tmp_path)
    src = file_source(str(xacro), {"reach": "0.5"})
    app = App(server, [src], rate=200, watch=False)
    try:
        r = app.robots[0]
        ids = node_ids(r.robot)
        poses = r.engine.poses()
        assert poses[ids["fore"]][2, 3] - poses[ids["upper"]][2, 3] == pytest.approx(0.5, abs=1e-12)
        xacro.write_text(xacro.read_text().replace('origin xyz="0 0 0.2"', 'origin xyz="0 0 0.25"'))
        assert app.reload() is True
        r = app.robots[0]
        poses = r.engine.poses()
        assert poses[ids["fore"]][2, 3] - poses[ids["upper"]][2, 3] == pytest.approx(0.5, abs=1e-12)
        assert poses[ids["hand"]][2, 3] - poses[ids["fore"]][2, 3] == pytest.approx(0.25, abs=1e-12)
    finally:
        app.close()


def test_serve_names_library_robots_and_reports_bad_names(tmp_path):
    """`panda-urdf` is example-robot-data's Panda (with the tool gizmo); an unknown `-urdf` name and a
    missing file are clear errors."""
    from cinegen_app.urdf.library import installed, urdf_path

    with pytest.raises(OSError):
        file_source(str(tmp_path / "nothing.urdf"), {})
    with pytest.raises((KeyError, OSError)):
        file_source("nosuchrobot-urdf", {})
    if "panda" not in installed():
        missing_robot_data("the panda-urdf library name NOT tested")
    src = file_source("panda-urdf", {})
    assert src.label == "panda (URDF)" and src.path == urdf_path("panda") and src.library == "panda"
    robot = next(iter(src.doc.robots.values()))
    assert [c.node for c in robot.sensor_constraints] == [node_ids(robot)["panda_hand_tcp"]]


def test_library_urdf_robots_are_listed_by_group_and_read_when_chosen(server):
    """Without a file, `cinegen serve` lists robots/ (read now) then every installed URDF robot in
    group order, unread; choosing one reads it and shows it with a gizmo on each end (the A1's four
    feet); a robot without a chain to drag (the iris: four rotors) shows with none, and one without
    any joint (the quadrotor) shows too."""
    from cinegen_app.commands.serve import library_sources
    from cinegen_app.urdf import library

    if not library.installed():
        missing_robot_data("the URDF library in the Robot dropdown NOT tested")
    sources = library_sources()
    urdf = [s for s in sources if s.library is not None]
    assert [s.label for s in urdf] == [library.label(n) for n in library.installed_by_group()]
    assert all(s.doc is None for s in urdf) and all(s.doc is not None for s in sources if s.library is None)
    assert sources.index(urdf[0]) == len(sources) - len(urdf), "robots/ first, then the URDF library"
    by_name = {s.library: s for s in urdf}
    app = App(server, [by_name["double_pendulum"], by_name["a1"], by_name["iris"], by_name["quadrotor"]],
              rate=200, watch=False)
    try:
        a1 = by_name["a1"]
        app.select(a1)
        assert app.current is a1 and a1.doc is not None and app.reload_error is None
        r = app.robots[0]
        ids = node_ids(r.robot)
        assert sorted(r.constraints) == sorted(ids[f] for f in ("FR_foot", "FL_foot", "RR_foot", "RL_foot"))
        app.select(by_name["iris"])
        assert app.current is by_name["iris"] and app.reload_error is None
        assert len(app.robots[0].constraints) == 0
        app.select(by_name["quadrotor"])
        assert app.current is by_name["quadrotor"] and app.reload_error is None
        assert not app.robots[0].robot.links
    finally:
        app.close()
