"""Generated geometry of URDF robots: a link without <visual> gets none (only its frame axes), a link
whose mesh is missing gets generated geometry and a warning, a RAFF robot keeps it everywhere.

Truths: the URDF text written here (which link has a <visual>), viser's own handles."""

from __future__ import annotations

import pytest
import viser

from cinegen_app.kinematics.tree import Kinematics
from cinegen_app.loading import load_robot
from cinegen_app.scene.drawing.robot_view import RobotView
from cinegen_app.urdf import node_names

ARM = """<robot name="arm">
  <link name="base"><visual><geometry><box size="0.2 0.2 0.05"/></geometry></visual></link>
  <link name="upper"><visual><geometry><cylinder radius="0.03" length="0.3"/></geometry></visual></link>
  <link name="fore"><visual><geometry><mesh filename="meshes/gone.stl"/></geometry></visual></link>
  <link name="flange"/>
  <link name="tool"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="upper"/><origin xyz="0 0 0.05"/>
    <axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
  <joint name="j2" type="revolute"><parent link="upper"/><child link="fore"/><origin xyz="0 0 0.3"/>
    <axis xyz="0 1 0"/><limit lower="-2" upper="2" effort="1" velocity="1"/></joint>
  <joint name="j3" type="fixed"><parent link="fore"/><child link="flange"/><origin xyz="0 0 0.2"/></joint>
  <joint name="j4" type="fixed"><parent link="flange"/><child link="tool"/>
    <origin xyz="0 0 0.1" rpy="0 0 0.785"/></joint>
</robot>
"""


@pytest.fixture
def server():
    s = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    yield s
    s.stop()


def build(server, path, root="/robots/arm"):
    doc = load_robot(path)
    (robot,) = doc.robots.values()
    kin = Kinematics(robot)
    view = RobotView(server, robot, root, radius=0.01)
    view.build(kin.forward(kin.home()))
    return doc, robot, view


def test_links_without_visual_draw_no_generated_geometry(tmp_path, server):
    (tmp_path / "arm.urdf").write_text(ARM)
    doc, robot, view = build(server, tmp_path / "arm.urdf")
    ids = node_names(robot)
    for link in ("base", "upper", "fore"):
        assert robot.node(ids[link]).draw_generated is True
    for link in ("flange", "tool"):
        nid = ids[link]
        assert robot.node(nid).draw_generated is False
        assert view.geom_nodes[nid] == [] and view.mesh_nodes[nid] == []
        assert view.node_handles[nid].name == f"/robots/arm/links/{nid}"
    # the missing mesh: a warning, and generated geometry shown in its place
    assert any("gone.stl" in w for w in doc.warnings), doc.warnings
    fore = ids["fore"]
    assert view.mesh_nodes[fore] == [] and view.geom_nodes[fore]
    view.apply_visibility(show_frames=False, show_meshes=True, show_geom=True)
    assert all(g.visible for g in view.geom_nodes[fore])
    # the primitives are drawn, their generated geometry hidden
    for link in ("base", "upper"):
        assert view.mesh_nodes[ids[link]] and not any(g.visible for g in view.geom_nodes[ids[link]])
    # what remains of flange and tool is their frame axes, shown with "show frames" only
    axes = {ax.name: ax for ax in view.axes}
    for link in ("flange", "tool"):
        ax = axes[f"/robots/arm/links/{ids[link]}/axes"]
        assert ax.visible is False
    view.apply_visibility(show_frames=True, show_meshes=True, show_geom=True)
    assert all(axes[f"/robots/arm/links/{ids[link]}/axes"].visible for link in ("flange", "tool"))
    # every node without a URDF <visual> (also the frames the converter adds between joints and
    # links) is marked; only the three links with one keep generated geometry
    marked = {nid for nid in [0, *robot.links, *robot.frames] if robot.node(nid).draw_generated}
    assert marked == {ids["base"], ids["upper"], ids["fore"]}


def test_urdf_without_any_visual_and_raff_keep_generated_geometry(tmp_path, server):
    bare = "\n".join(line for line in ARM.splitlines() if "<visual>" not in line)
    bare = bare.replace('<robot name="arm">', '<robot name="arm">\n  <link name="base"/>\n  <link name="upper"/>\n'
                        '  <link name="fore"/>')
    (tmp_path / "bare.urdf").write_text(bare)
    _, robot, view = build(server, tmp_path / "bare.urdf")
    assert all(robot.node(n).draw_generated for n in [0, *robot.links, *robot.frames])
    ids = node_names(robot)
    assert view.geom_nodes[ids["upper"]] and view.geom_nodes[ids["tool"]]

    from cinegen_app.library import robots_dir
    _, raff, rview = build(server, robots_dir() / "panda.raff", "/robots/panda")
    assert all(raff.node(n).draw_generated for n in [0, *raff.links, *raff.frames])
    assert all(rview.geom_nodes[n] for n in raff.links)


def test_replay_drawing_draws_urdf_visuals_and_no_generated_geometry_without_them(tmp_path, server):
    from cinegen_app.scene.replay.drawings import RobotDrawing

    (tmp_path / "arm.urdf").write_text(ARM)
    (robot,) = load_robot(tmp_path / "arm.urdf").robots.values()
    d = RobotDrawing(server, robot, "/replay/arm")
    ids = node_names(robot)
    names = {link: [h.name for h in d.drawn.get(ids[link], [])] for link in ids}
    assert names["base"] == ["/replay/arm/base/visual/0"]
    assert names["upper"] == [f"/replay/arm/links/{ids['upper']}/visual/0"]
    assert names["fore"] and all("/geom/" in n for n in names["fore"])  # the missing mesh
    assert names["flange"] == [] and names["tool"] == []
