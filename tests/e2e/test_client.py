"""The headless client against a plain, in-process viser server.

Truth: the server-side viser API (what we set there must be what the client reads; what the client
sends must arrive in the server's callbacks) and docs/viser-wire.md (the
dragging client gets no echo; a version mismatch closes with 1002).
"""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

import viser

from cinegen_app.client import Client, ClientError, matrix_to_pose, pose_matrix


@pytest.fixture(scope="module")
def server():
    srv = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    srv.scene.add_frame("/robots/demo", position=(0.5, 0.0, 0.0))
    srv.scene.add_frame("/robots/demo/links/1", position=(0.1, 0.2, 0.3), wxyz=(np.cos(0.3), 0.0, 0.0, np.sin(0.3)))
    srv.scene.add_frame("/robots/demo/links/2", position=(0.0, 0.0, 0.4))
    srv.scene.add_frame("/robots/demo/links/10", position=(0.0, 0.0, 0.5))
    giz = srv.scene.add_transform_controls("/robots/demo/gizmos/2", position=(0.0, 0.0, 0.4))
    events: list[tuple[str, tuple, tuple]] = []
    ev_lock = threading.Lock()

    @giz.on_update
    async def _(e):  # async: viser runs it on its event loop, in message order
        with ev_lock:
            events.append((e.phase, tuple(giz.position), tuple(giz.wxyz)))

    slider = srv.gui.add_slider("q1 (deg)", min=-90.0, max=90.0, step=0.5, initial_value=10.0)
    button = srv.gui.add_button("Reset")
    pressed = threading.Event()
    slid: list[float] = []
    button.on_click(lambda e: pressed.set())
    slider.on_update(lambda e: slid.append(slider.value))
    srv.gui.add_markdown("**status**: converged")
    url = f"http://127.0.0.1:{srv.get_port()}"
    yield dict(srv=srv, url=url, giz=giz, events=events, ev_lock=ev_lock, pressed=pressed, slid=slid, slider=slider)
    srv.stop()


def test_sees_nodes_gizmos_and_gui(server):
    """What the server created (frames, transform controls, GUI) is what the client lists."""
    with Client.connect(server["url"]) as c:
        c.wait_for_scene(5)
        assert c.robots() == ["demo"]
        assert c.links("demo") == ["1", "2", "10"]  # natural order
        assert c.gizmos("demo") == ["2"]
        assert c.node("/robots/demo/gizmos/2").type == "TransformControlsMessage"
        assert {"q1 (deg)", "Reset"} <= set(c.gui_labels())
        assert c.gui_value("q1 (deg)") == pytest.approx(10.0)
        assert c.gui("Reset").kind == "button"
        assert any("converged" in t for t in c.gui_texts())


def test_poses_follow_the_server(server):
    """pose() composes the parent chain: /robots/demo at x=0.5 then link 1 at (0.1,0.2,0.3) rotated 0.6 rad about z;
    a later server-side change arrives as SetPosition/SetOrientation."""
    srv = server["srv"]
    with Client.connect(server["url"]) as c:
        c.wait_for_scene(5)
        t = c.pose("/robots/demo/links/1")
        assert t[:3, 3] == pytest.approx([0.6, 0.2, 0.3], abs=1e-6)
        a = 0.6
        assert t[:3, :3] == pytest.approx(np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]]), abs=1e-6)
        assert c.local_pose("/robots/demo/links/1")[:3, 3] == pytest.approx([0.1, 0.2, 0.3], abs=1e-6)
        n0 = c.pose_updates("/robots/demo/links/2")
        srv.scene.add_frame("/robots/demo/links/2", position=(0.0, 0.0, 0.4))  # same node, re-created
        h = srv.scene.add_frame("/robots/demo/links/3")
        h.position = (0.01, 0.02, 0.03)
        h.wxyz = (0.0, 1.0, 0.0, 0.0)
        c.wait_for(lambda: c.has_node("/robots/demo/links/3") and c.local_pose("/robots/demo/links/3")[0, 3] > 0.005, 5)
        t3 = c.local_pose("/robots/demo/links/3")
        assert t3[:3, 3] == pytest.approx([0.01, 0.02, 0.03], abs=1e-7)
        assert t3[:3, :3] == pytest.approx(np.diag([1.0, -1.0, -1.0]), abs=1e-7)  # 180 deg about x
        assert c.pose_updates("/robots/demo/links/2") >= n0
        h.remove()
        c.wait_for(lambda: not c.has_node("/robots/demo/links/3"), 5)


def test_drag_fires_server_callbacks_with_sent_poses(server):
    """drag() = start, one update per pose, end; the server's on_update sees exactly the poses sent (in the
    gizmo's parent frame: the world pose minus the /robots/demo offset of x=0.5)."""
    giz = server["giz"]
    with server["ev_lock"]:
        server["events"].clear()
    path = [np.array([0.5 + 0.002 * i, 0.0, 0.4]) for i in range(1, 11)]
    q = (np.cos(0.1), np.sin(0.1), 0.0, 0.0)
    with Client.connect(server["url"]) as c:
        c.wait_for_scene(5)
        start = c.pose("/robots/demo/gizmos/2")
        assert start[:3, 3] == pytest.approx([0.5, 0.0, 0.4])
        c.drag("/robots/demo/gizmos/2", path + [pose_matrix([0.52, 0.01, 0.4], q)])
        deadline = time.monotonic() + 5
        while time.monotonic() < deadline:
            with server["ev_lock"]:
                if server["events"] and server["events"][-1][0] == "end":
                    break
            time.sleep(0.01)
    with server["ev_lock"]:
        ev = list(server["events"])
    kinds = [e[0] for e in ev]
    assert kinds == ["start"] + ["update"] * 11 + ["end"]
    for e, p in zip(ev[1:11], path):
        assert e[1] == pytest.approx(tuple(p - [0.5, 0, 0]), abs=1e-9)
        assert e[2] == pytest.approx((1.0, 0.0, 0.0, 0.0), abs=1e-9)
    assert ev[11][1] == pytest.approx((0.02, 0.01, 0.4), abs=1e-9)
    assert np.abs(ev[11][2]) == pytest.approx(np.abs(q), abs=1e-9)
    assert tuple(giz.position) == pytest.approx((0.02, 0.01, 0.4), abs=1e-9)


def test_other_client_sees_the_drag(server):
    """docs/viser-wire.md: the dragging client gets no echo, other clients do (SetPosition of the gizmo)."""
    with Client.connect(server["url"]) as a, Client.connect(server["url"]) as b:
        a.wait_for_scene(5)
        b.wait_for_scene(5)
        target = np.array([0.55, -0.03, 0.41])
        a.drag("/robots/demo/gizmos/2", [target])
        b.wait_for(lambda: np.allclose(b.pose("/robots/demo/gizmos/2")[:3, 3], target, atol=1e-9), 5)
        assert a.pose("/robots/demo/gizmos/2")[:3, 3] == pytest.approx(target)  # local mirror moved


def test_press_and_set_value_reach_callbacks(server):
    """press() fires the button's on_click; set_value() sets the slider value and fires on_update."""
    server["pressed"].clear()
    with Client.connect(server["url"]) as c, Client.connect(server["url"]) as other:
        c.wait_for_scene(5)
        other.wait_for_scene(5)
        c.press("Reset")
        assert server["pressed"].wait(5)
        c.set_value("q1 (deg)", 42.5)
        deadline = time.monotonic() + 5
        while server["slider"].value != 42.5 and time.monotonic() < deadline:
            time.sleep(0.01)
        assert server["slider"].value == 42.5
        assert c.gui_value("q1 (deg)") == 42.5
        other.wait_for(lambda: other.gui_value("q1 (deg)") == 42.5, 5)  # broadcast to the other client
        with pytest.raises(ClientError, match="no GUI component labelled"):
            c.press("No such button")


def test_version_mismatch_is_a_clear_error(server):
    """docs/viser-wire.md: another viser version in the subprotocol -> server closes 1002 'Version mismatch'."""
    with pytest.raises(ClientError, match=r"different viser version \(1\.1\.1\).*0\.0\.1"):
        Client.connect(server["url"], version="0.0.1", timeout=5)


def test_unreachable_server_is_a_clear_error():
    """Nothing listens on port 1 of loopback: a ClientError saying so, not a hang."""
    with pytest.raises(ClientError, match="cannot connect"):
        Client.connect("http://127.0.0.1:1", timeout=2)


def test_pose_helpers_round_trip():
    """matrix_to_pose inverts pose_matrix (quaternion up to sign)."""
    rng = np.random.default_rng(1)
    for _ in range(50):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        p = rng.normal(size=3)
        t = pose_matrix(p, q)
        assert t[:3, :3] @ t[:3, :3].T == pytest.approx(np.eye(3), abs=1e-12)
        p2, q2 = matrix_to_pose(t)
        assert p2 == pytest.approx(p)
        assert abs(np.dot(q2, q)) == pytest.approx(1.0)


def test_set_camera_reports_an_opencv_camera(server):
    """Truth: viser's camera convention (OpenCV: x right, y down, z forward). A camera at -y looking at
    the origin with +z up has x = world +x, y = world -z, z = world +y, as the server sees it."""
    from cinegen_app.client import quat_to_matrix

    srv = server["srv"]
    with Client.connect(server["url"]) as cl:
        cl.wait_for_scene()
        before = set(srv.get_clients())
        cl.set_camera(position=(0.0, -1.0, 0.0), look_at=(0.0, 0.0, 0.0), up=(0.0, 0.0, 1.0))
        deadline = time.monotonic() + 5
        R = None
        while time.monotonic() < deadline:
            for cid, handle in srv.get_clients().items():
                if np.allclose(handle.camera.position, (0.0, -1.0, 0.0), atol=1e-9):
                    R = quat_to_matrix(handle.camera.wxyz)
            if R is not None:
                break
            time.sleep(0.02)
        assert R is not None, f"server never saw the camera (clients before: {before})"
        np.testing.assert_allclose(R[:, 0], [1.0, 0.0, 0.0], atol=1e-9)
        np.testing.assert_allclose(R[:, 1], [0.0, 0.0, -1.0], atol=1e-9)
        np.testing.assert_allclose(R[:, 2], [0.0, 1.0, 0.0], atol=1e-9)
