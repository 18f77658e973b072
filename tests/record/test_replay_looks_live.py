"""A replayed robot looks exactly like the live one: `cinegen replay` and the published page hold the
scene the live app holds at the same joint vector.

For the MiniDelta and the Stewart platform: the live app (in process) is dragged away from home
through the project's client, its converged joint vector is recorded, and that recording is
replayed (the real `Replay`, timeline GUI and all) and published (`record_scene`, read back from
the `.viser` bytes). Truth: the live app's own scene as its client mirrors it. Compared under the
robot's root (names relative to it): the set of nodes and their kinds, visibility, geometry
(vertices, faces, colour, opacity, GLB bytes) and world poses (1e-6 m, 1e-6 rad); the plates and
the Delta's parallelogram bars are among them; the replay's camera is the live one.
"""

from __future__ import annotations

import numpy as np
import pytest
import viser

from cinegen_app import load_raff
from cinegen_app.client import Client, SceneMirror, decode_scene_file
from cinegen_app.record.reader import open_recording
from cinegen_app.record.recorder import Recorder, joint_names_and_kinds, robot_source_from_file
from cinegen_app.scene.app import App, Source
from cinegen_app.scene.replay.player import Replay
from cinegen_app.scene.replay.static_page import record_scene

from .conftest import ROOT

T0 = 1_700_000_000.0  # s: the recording's first sample (home); the moved q one second later
#: what the live robot is dragged by: translation (m) and a rotation about x (rad, the Stewart only)
ROBOTS = {
    "minidelta": ("minidelta.raff", 30, np.array([0.015, -0.010, -0.020]), 0.0),
    "stewart": ("stewart.raff", 70, np.array([0.012, 0.008, 0.015]), np.radians(4.0)),
}
#: subtrees that are not the robot's drawing: the live app's input gizmos, the replay's target spheres
NOT_DRAWN = ("gizmos", "targets")
GEOMETRY = ("vertices", "faces", "color", "opacity", "glb_data", "side", "flat_shading", "wireframe", "scale")


def drawn_nodes(names, node, world, root: str) -> dict[str, tuple]:
    """{name relative to `root`: (kind, visible, props, world 4x4)} of the robot's drawing."""
    out = {}
    for name in names:
        if not name.startswith(root + "/"):
            continue
        rel = name[len(root) + 1:]
        if rel.split("/")[0] in NOT_DRAWN:
            continue
        n = node(name)
        out[rel] = (n.type, n.visible, n.props, world(name))
    return out


def client_nodes(c: Client, root: str) -> dict[str, tuple]:
    names = c.nodes()
    poses = c.poses(names)  # one consistent snapshot
    return drawn_nodes(names, c.node, poses.__getitem__, root)


def file_nodes(data: bytes, root: str) -> dict[str, tuple]:
    """The scene a `.viser` recording ends with (every message applied, as its player does)."""
    messages, _ = decode_scene_file(data)
    mirror = SceneMirror()
    for t, m in messages:
        mirror.apply(m, t)
    return drawn_nodes(list(mirror.nodes), mirror.effective, mirror.world, root)


def rx(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


@pytest.fixture(scope="module", params=sorted(ROBOTS))
def scenes(request, tmp_path_factory):
    """(robot name, live nodes, replayed nodes, published nodes, live camera, replay camera)."""
    name = request.param
    fname, gizmo_node, shift, turn = ROBOTS[name]
    path = ROOT / "robots" / fname
    root = f"/robots/{name}"
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    app = App(server, [Source(fname, path, load_raff(path))], rate=500, watch=False)
    try:
        v = app.robots[0]
        with Client.connect(f"http://127.0.0.1:{server.get_port()}") as c:
            c.wait_for_scene()
            gizmo = f"{root}/gizmos/{gizmo_node}"
            c.wait_for(lambda: c.has_node(gizmo), what="the gizmo")
            target = c.pose(gizmo)
            target[:3, 3] += shift
            target[:3, :3] = rx(turn) @ target[:3, :3]
            c.drag(gizmo, [target])
            links = [f"{root}/links/{k}" for k in c.links(name)]

            def settled():
                """The engine converged on the target and the client holds what it published."""
                res = v.engine.last_result
                if res is None or res.status != "converged":
                    return None
                q = v.engine.q
                fk = v.kin.forward(q)
                off = np.asarray(v.view.root_handle.position)
                if np.linalg.norm(off + fk[gizmo_node][:3, 3] - target[:3, 3]) > 1e-4:
                    return None
                for link in links:
                    nid = int(link.rsplit("/", 1)[1])
                    if np.abs(c.pose(link)[:3, 3] - (off + fk[nid][:3, 3])).max() > 2e-7:
                        return None
                return (q.copy(),)

            (q,) = c.wait_for(settled, timeout=60, what=f"{name} converged at the dragged target")
            live = client_nodes(c, root)
            live_cam = dict(c.camera)
    finally:
        app.close()
        server.stop()
    home = v.kin.home()
    assert np.abs(q - home).max() > 0.01  # moved away from home: the comparison is not of the start pose

    names, _ = joint_names_and_kinds(v.robot)
    rec = Recorder()
    mcap = rec.start(tmp_path_factory.mktemp(f"looks-{name}"), {name: robot_source_from_file(path)})
    rec.joints(name, "commanded", T0, names, home)
    rec.joints(name, "commanded", T0 + 1.0, names, q)
    rec.stop()
    recording = open_recording(mcap)

    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    replay = Replay(server, recording)
    try:
        replay.seek(1.0)
        with Client.connect(f"http://127.0.0.1:{server.get_port()}") as c:
            c.wait_for_scene()
            replayed = client_nodes(c, root)
            replay_cam = dict(c.camera)
    finally:
        replay.close()
        server.stop()
    data, _ = record_scene(recording)
    return name, live, replayed, file_nodes(data, root), live_cam, replay_cam


def assert_same_drawing(live: dict, other: dict, what: str) -> None:
    assert sorted(other) == sorted(live), (what, sorted(set(live) ^ set(other)))
    for rel, (kind, visible, props, T) in live.items():
        okind, ovisible, oprops, oT = other[rel]
        assert okind == kind and ovisible == visible, (what, rel, kind, okind, visible, ovisible)
        for key in GEOMETRY:
            a, b = props.get(key), oprops.get(key)
            if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
                np.testing.assert_array_equal(np.asarray(b), np.asarray(a), err_msg=f"{what} {rel} {key}")
            else:
                assert b == a, (what, rel, key, a, b)
        np.testing.assert_allclose(oT[:3, 3], T[:3, 3], atol=1e-6, err_msg=f"{what} {rel} position")
        cos = np.clip((np.trace(T[:3, :3].T @ oT[:3, :3]) - 1.0) / 2.0, -1.0, 1.0)
        assert np.arccos(cos) < 1e-6, (what, rel, np.arccos(cos))


def test_replay_and_published_page_hold_the_live_scene(scenes):
    name, live, replayed, published, live_cam, replay_cam = scenes
    meshes = [rel for rel, (kind, *_rest) in live.items() if kind in ("MeshMessage", "GlbMessage")]
    assert len(meshes) > 20, meshes  # the robot is drawn (files, generated geometry, plates)
    # the plates of the platform and of the base; the Delta's forearms as parallelogram bars
    assert "base/geom/plate" in live
    assert any(rel.startswith("links/") and rel.endswith("/geom/plate") for rel in live)
    if name == "minidelta":
        bars = {rel for rel in live if rel.startswith("bars/") and rel.count("/") == 2}
        assert len(bars) == 6 and all(live[b][1] for b in bars), bars  # 3 forearms x 2 bars, shown
    assert_same_drawing(live, replayed, "replay")
    assert_same_drawing(live, published, "published page")
    for key in ("position", "look_at", "up_direction"):
        np.testing.assert_allclose(replay_cam[key], live_cam[key], atol=1e-9, err_msg=key)
