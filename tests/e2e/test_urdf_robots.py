"""`cinegen serve panda-urdf` / `ur5-urdf` (example-robot-data's URDFs with their meshes) driven through
the headless client: the meshes are in the scene, the tool follows a dragged gizmo, the Panda's
fingers move together.

Truths: the URDF files themselves (which links have a `<visual>`, read with lxml), the target poses
we send, and yourdfpy's forward kinematics (an independent URDF implementation that honours mimic
joints) for the fingers relative to the hand.
"""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from e2e_helpers import settled

from cinegen_app.client import Client, ClientError

pytestmark = pytest.mark.e2e


def visual_links(path) -> list[str]:
    """Names of the URDF links that have at least one <visual> (read straight from the XML)."""
    from lxml import etree

    root = etree.parse(str(path)).getroot()
    return [link.get("name") for link in root.findall("link") if link.find("visual") is not None]


def node_ids(path) -> dict[str, int]:
    from cinegen_app.urdf import node_names
    from cinegen_app.urdf.converting import load_urdf

    doc = load_urdf(path)
    return node_names(next(iter(doc.robots.values())))


def node_path(robot: str, nid: int) -> str:
    return f"/robots/{robot}/base" if nid == 0 else f"/robots/{robot}/links/{nid}"


def check_meshes(c: Client, robot: str, path) -> None:
    ids = node_ids(path)
    links = visual_links(path)
    assert links, "the URDF has visuals"
    for link in links:
        node = node_path(robot, ids[link])
        mesh = f"{node}/visual/0"
        assert c.has_node(mesh), f"link {link}: no {mesh} in the scene"
        assert c.node(mesh).type == "MeshMessage"
        for part in ("body", "joint"):  # generated geometry hidden where the node has meshes
            g = f"{node}/geom/{part}"
            if c.has_node(g):
                assert not c.node(g).visible, f"link {link}: generated {part} shown over its mesh"


def drag_tool(c: Client, robot: str, tool_node: int, dx: float = 0.050) -> None:
    """Drag the tool gizmo `dx` m along x in 25 steps; the published tool pose ends within 1 mm of
    the target with its orientation held (0.5 deg)."""
    gizmo, link = f"/robots/{robot}/gizmos/{tool_node}", node_path(robot, tool_node)
    c.press("Reset to home")
    c.press("free")
    start = settled(c, link)
    assert np.abs(c.pose(gizmo) - start).max() < 1e-4, "the released gizmo sits on its link"
    path = []
    for i in range(1, 26):
        t = start.copy()
        t[0, 3] += dx * i / 25
        path.append(t)
    c.drag_start(gizmo)
    try:
        for t in path:
            c.drag_update(gizmo, t)
            time.sleep(0.01)
        try:
            c.wait_for(lambda: np.linalg.norm(c.pose(link)[:3, 3] - path[-1][:3, 3]) < 1e-3, timeout=10)
        except ClientError:
            pass  # measured below
    finally:
        c.drag_end(gizmo)
    end = settled(c, link)
    err = np.linalg.norm(end[:3, 3] - path[-1][:3, 3])
    assert err < 1e-3, f"{robot} tool {err * 1e3:.3f} mm from the target"
    assert np.linalg.norm(end[:3, 3] - start[:3, 3]) > dx - 1e-3  # it did move
    cosang = (np.trace(start[:3, :3].T @ end[:3, :3]) - 1) / 2
    assert math.degrees(math.acos(min(1.0, cosang))) < 0.5
    c.press("Reset to home")


def test_panda_urdf_meshes_are_in_the_scene(panda_urdf):
    """Every Panda link with a <visual> has its mesh under its node; generated geometry is hidden there."""
    path, srv = panda_urdf
    with Client.connect(srv.url) as c:
        c.wait_for_scene()
        assert c.robots() == ["panda"]
        check_meshes(c, "panda", path)
        assert c.gizmos("panda") == [str(node_ids(path)["panda_hand_tcp"])]


def test_panda_urdf_hand_follows_a_50mm_drag(panda_urdf):
    path, srv = panda_urdf
    with Client.connect(srv.url) as c:
        c.wait_for_scene()
        drag_tool(c, "panda", node_ids(path)["panda_hand_tcp"])


def test_panda_urdf_fingers_move_together(panda_urdf):
    """Moving finger joint 1 to 20 mm (its slider) moves both fingers: each finger's pose relative to the
    hand equals yourdfpy's at finger_joint1 = 0.02 m (finger_joint2 mimics it), to 0.1 mm."""
    import yourdfpy  # the test extra's second reference
    path, srv = panda_urdf
    ids = node_ids(path)
    model = yourdfpy.URDF.load(str(path), load_meshes=False, build_scene_graph=True)
    model.update_cfg({"panda_finger_joint1": 0.02})
    hand_T = lambda n: np.linalg.inv(model.get_transform("panda_hand")) @ model.get_transform(n)  # noqa: E731
    want = {n: hand_T(n) for n in ("panda_leftfinger", "panda_rightfinger")}
    assert abs(want["panda_leftfinger"][1, 3] - want["panda_rightfinger"][1, 3]) > 0.039  # 2 x 20 mm apart
    with Client.connect(srv.url) as c:
        c.wait_for_scene()
        c.press("Reset to home")
        c.set_value("panda_finger_joint1", 20.0)  # a URDF joint's slider carries its name
        hand = node_path("panda", ids["panda_hand"])

        def errors() -> dict[str, float]:
            h = c.pose(hand)
            return {n: float(np.abs(np.linalg.inv(h) @ c.pose(node_path("panda", ids[n])) - want[n])[:3, 3].max())
                    for n in want}
        try:
            c.wait_for(lambda: max(errors().values()) < 1e-4, timeout=10)
        except ClientError:
            pass
        e = errors()
        c.press("Reset to home")
        c.press("free")
        assert max(e.values()) < 1e-4, f"fingers from where yourdfpy puts them (mm): " + ", ".join(
            f"{n} {v * 1e3:.2f}" for n, v in e.items())


def test_ur5_urdf_meshes_and_tool_drag(ur5_urdf):
    path, srv = ur5_urdf
    with Client.connect(srv.url) as c:
        c.wait_for_scene()
        assert c.robots() == ["ur5"]
        check_meshes(c, "ur5", path)
        drag_tool(c, "ur5", node_ids(path)["tool0"])
