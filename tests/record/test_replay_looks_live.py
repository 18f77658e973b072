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

from contextlib import contextmanager

import numpy as np
import pytest
import viser

import browser_helpers as B

from cinegen_app import Kinematics, load_raff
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


@contextmanager
def live_dragged(name: str):
    """The live app (in process) serving `name`, its gizmo dragged away from home and the engine
    converged there; yields (url, live robot, connected client, converged q)."""
    fname, gizmo_node, shift, turn = ROBOTS[name]
    path = ROOT / "robots" / fname
    root = f"/robots/{name}"
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    app = App(server, [Source(fname, path, load_raff(path))], rate=500, watch=False)
    url = f"http://127.0.0.1:{server.get_port()}"
    try:
        v = app.robots[0]
        with Client.connect(url) as c:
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
            assert np.abs(q - v.kin.home()).max() > 0.01  # away from home: not the start pose compared
            yield url, v, c, q
    finally:
        app.close()
        server.stop()


def recording_at(name: str, robot, q, folder):
    """A recording of `name`: home at T0, `q` one second later (what the live app would write)."""
    names, _ = joint_names_and_kinds(robot)
    rec = Recorder()
    mcap = rec.start(folder, {name: robot_source_from_file(ROOT / "robots" / ROBOTS[name][0])})
    rec.joints(name, "commanded", T0, names, Kinematics(robot).home())
    rec.joints(name, "commanded", T0 + 1.0, names, q)
    rec.stop()
    return open_recording(mcap)


@contextmanager
def replayed(recording):
    """`cinegen replay`'s player (timeline GUI and all) on its own server, at the recording's end; yields its URL."""
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    replay = Replay(server, recording)
    try:
        replay.seek(recording.end - recording.start)
        yield f"http://127.0.0.1:{server.get_port()}"
    finally:
        replay.close()
        server.stop()


@pytest.fixture(scope="module", params=sorted(ROBOTS))
def scenes(request, tmp_path_factory):
    """(robot name, live nodes, replayed nodes, published nodes, live camera, replay camera)."""
    name = request.param
    root = f"/robots/{name}"
    with live_dragged(name) as (_url, v, c, q):
        live = client_nodes(c, root)
        live_cam = dict(c.camera)
    recording = recording_at(name, v.robot, q, tmp_path_factory.mktemp(f"looks-{name}"))
    with replayed(recording) as url, Client.connect(url) as c:
        c.wait_for_scene()
        replayed_nodes = client_nodes(c, root)
        replay_cam = dict(c.camera)
    data, _ = record_scene(recording)
    return name, live, replayed_nodes, file_nodes(data, root), live_cam, replay_cam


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


#: Share of the compared pixels (the canvas left of the GUI panels) that may differ between the live
#: and the replayed picture: software WebGL draws the same scene the same way, a few edge pixels aside.
CHANGED_MAX = 0.003


@pytest.mark.browser
def test_replayed_minidelta_looks_like_the_live_one_in_chromium(tmp_path):
    """The same q and camera (both servers aim the browser's camera as the live app does): the
    live and the replayed MiniDelta give the same picture left of the GUI panels, the live app's
    input gizmo removed (the replay has none)."""
    B.require_chromium()
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        browser = B.launch(p)
        try:
            with live_dragged("minidelta") as (url, v, _c, _q):
                v.remove_constraint(ROBOTS["minidelta"][1])  # its gizmo and status ball go
                page = browser.new_page(viewport={"width": 1000, "height": 640})
                B.open_app(page, url)
                live = B.stable_screenshot(page, path=tmp_path / "live.png")
                q = v.engine.q.copy()  # what the picture shows
                page.close()
            recording = recording_at("minidelta", v.robot, q, tmp_path)
            with replayed(recording) as url:
                page = browser.new_page(viewport={"width": 1000, "height": 640})
                page.goto(url)
                page.get_by_role("button", name="Play").wait_for(timeout=30_000)
                page.locator("canvas").first.wait_for(timeout=30_000)
                again = B.stable_screenshot(page, path=tmp_path / "replayed.png")
                page.close()
        finally:
            browser.close()
    left = slice(0, int(0.55 * live.shape[1]))  # the GUI panels differ; the robot is left of them
    a, b = live[:, left], again[:, left]
    drawn = (a.max(axis=2) - a.min(axis=2) > 60).mean()
    assert drawn > 0.02, drawn  # the robot's saturated colours are in the compared part
    changed = (np.abs(a - b).max(axis=2) > 40).mean()
    assert changed < CHANGED_MAX, (changed, tmp_path)
