"""`cinegen serve robots/panda.raff --token T` on loopback (roles on) driven by headless clients:
without the token nothing changes, with it the robot moves, control passes between operators.

Truths: the published link poses and the joint values recovered from them with the
Khalil-Kleinfinger transform of conftest (independent of cinegen_app.kinematics), the GUI
slider values, and the target poses we send.
"""

from __future__ import annotations

import time

import numpy as np
import pytest
from pathlib import Path

import browser_helpers as B
from e2e_helpers import serving, settled

from cinegen_app.client import Client, ClientError
from cinegen_app.library import robots_dir
from cinegen_app.testing import ServerProcess

pytestmark = pytest.mark.e2e

TOKEN = "e2e-operator-token-0123"
REPO = Path(__file__).resolve().parents[2]
ROBOTS = robots_dir()
ROOT = "/robots/panda"
GIZMO = f"{ROOT}/gizmos/8"
FLANGE = f"{ROOT}/links/8"


@pytest.fixture(scope="module")
def roles_server():
    srv = ServerProcess([ROBOTS / "panda.raff"], cwd=REPO, extra_args=["--token", TOKEN])
    yield from serving(srv, "cinegen serve panda.raff --token")


def _state(c: Client, robot, joints_from_poses):
    poses = {n: c.pose(n) for n in c.nodes() if n.startswith(f"{ROOT}/links/") or n == f"{ROOT}/base"}
    sliders = {g.label: g.value for g in c.gui_components() if g.kind == "slider" and g.label.startswith("joint")}
    return poses, joints_from_poses(robot, poses, ROOT), sliders


def _release_all(url: str) -> None:
    with Client.connect(url, token=TOKEN) as op:
        op.wait_for_scene()
        op.press("Take control")
        op.press("Reset to home")
        op.press("free")
        settled(op, FLANGE)
        op.press("Release control")
        time.sleep(0.3)


def test_printed_urls_and_no_token_in_logs(roles_server):
    deadline = time.monotonic() + 10
    while "roles on" not in roles_server.output and time.monotonic() < deadline:
        time.sleep(0.1)
    out = roles_server.output
    assert f"?websocket=ws://127.0.0.1:{roles_server.port}/?token={TOKEN}" in out
    assert f"viewer URL: http://127.0.0.1:{roles_server.port}/" in out
    # the token appears only in the operator URL line; log lines show a prefix
    assert [line for line in out.splitlines() if TOKEN in line] == \
        [line for line in out.splitlines() if line.startswith("operator URL")]
    assert f"operator token {TOKEN[:4]}…" in out


def test_without_token_200_attempts_change_nothing(roles_server, robot_model, joints_from_poses):
    robot = robot_model("panda")
    _release_all(roles_server.url)
    with Client.connect(roles_server.url) as watcher, Client.connect(roles_server.url) as viewer:
        watcher.wait_for_scene()
        viewer.wait_for_scene()
        settled(watcher, FLANGE, quiet=0.6)
        poses0, q0, sliders0 = _state(watcher, robot, joints_from_poses)
        g0 = viewer.pose(GIZMO)
        slider = next(iter(sliders0))
        for k in range(200):
            t = g0.copy()
            t[:3, 3] += 0.04 * np.array([np.cos(k), np.sin(k), 0.5])
            viewer.drag(GIZMO, [t])
            viewer.set_value(slider, float(sliders0[slider]) + 10.0 + (k % 7))
            viewer.press(["Reset to home", "free", "Take control"][k % 3])
            viewer.click(f"{ROOT}/links/{3 + k % 4}/geom/body")
            viewer.set_value("Robot", "stewart.raff")
        time.sleep(1.5)  # anything accepted would have been published by now
        assert viewer.connected, viewer.close_reason  # ignored, not over the rate
        poses1, q1, sliders1 = _state(watcher, robot, joints_from_poses)
        assert poses1.keys() == poses0.keys()
        for n in poses0:
            assert np.array_equal(poses1[n], poses0[n]), n
        assert q1 == q0 and sliders1 == sliders0
        assert watcher.gizmos("panda") == ["8"]  # no link click added a gizmo
        assert "In control: <b>nobody</b>" in " ".join(watcher.gui_texts())
    assert "ignored gizmo" in roles_server.output and "(viewer)" in roles_server.output


def test_with_token_the_drag_moves_the_flange(roles_server, robot_model, joints_from_poses):
    robot = robot_model("panda")
    _release_all(roles_server.url)
    with Client.connect(roles_server.url) as watcher, Client.connect(roles_server.url, token=TOKEN) as op:
        watcher.wait_for_scene()
        op.wait_for_scene()
        _, q0, _ = _state(watcher, robot, joints_from_poses)
        target = op.pose(GIZMO)
        target[2, 3] -= 0.05
        op.drag(GIZMO, [target])
        watcher.wait_for(lambda: np.linalg.norm(watcher.pose(FLANGE)[:3, 3] - target[:3, 3]) < 1e-3, 10)
        _, q1, _ = _state(watcher, robot, joints_from_poses)
        assert max(abs(q1[j] - q0[j]) for j in q0) > 1e-3
        watcher.wait_for(lambda: "client" in " ".join(t for t in watcher.gui_texts() if "In control" in t)
                         and "nobody" not in " ".join(t for t in watcher.gui_texts() if "In control" in t), 5)
        op.press("Reset to home")
        settled(watcher, FLANGE)
        op.press("Release control")


def test_control_hand_over_between_two_operators(roles_server):
    _release_all(roles_server.url)
    url = roles_server.url
    with Client.connect(url, token=TOKEN) as a, Client.connect(url, token=TOKEN) as b:
        a.wait_for_scene()
        b.wait_for_scene()
        a.press("Take control")
        a.wait_for(lambda: any("In control" in t and "nobody" not in t for t in a.gui_texts()), 5)
        start = settled(a, FLANGE)
        # b is not in control: its drag changes nothing
        t = b.pose(GIZMO)
        t[2, 3] -= 0.05
        b.drag(GIZMO, [t])
        time.sleep(1.0)
        assert np.array_equal(a.pose(FLANGE), start)
        # a is active: b cannot take control yet (idle rule), a releases, b takes it and drives
        b.press("Take control")
        time.sleep(0.5)
        b.drag(GIZMO, [t])
        time.sleep(1.0)
        assert np.array_equal(a.pose(FLANGE), start)
        a.press("Release control")
        time.sleep(0.3)
        b.press("Take control")
        time.sleep(0.3)
        b.drag(GIZMO, [t])
        a.wait_for(lambda: np.linalg.norm(a.pose(FLANGE)[:3, 3] - t[:3, 3]) < 1e-3, 10)
        # now a is refused until b lets go; b closes its page: control is free again
        moved = settled(a, FLANGE)
        u = a.pose(GIZMO)
        u[2, 3] += 0.03
        a.drag(GIZMO, [u])
        time.sleep(1.0)
        assert np.array_equal(a.pose(FLANGE), moved)
        b.close()
        time.sleep(0.5)
        a.wait_for(lambda: any("In control: <b>nobody</b>" in t for t in a.gui_texts()), 5)
        a.drag(GIZMO, [u])  # the first operator to act takes control
        a.wait_for(lambda: np.linalg.norm(a.pose(FLANGE)[:3, 3] - u[:3, 3]) < 1e-3, 10)
        a.press("Reset to home")
        settled(a, FLANGE)
        a.press("Release control")


def test_flooding_viewer_is_slowed_and_the_operator_still_drives(roles_server):
    _release_all(roles_server.url)
    with Client.connect(roles_server.url) as flood, Client.connect(roles_server.url, token=TOKEN) as op:
        flood.wait_for_scene()
        op.wait_for_scene()
        start = op.pose(FLANGE)
        msg = {"type": "TransformControlsUpdateMessage", "name": GIZMO, "wxyz": [1.0, 0.0, 0.0, 0.0],
               "position": [0.3, 0.3, 0.3], "owner": ""}
        for _ in range(20000):
            flood.send(msg)
        assert np.array_equal(op.pose(FLANGE), start)
        target = op.pose(GIZMO)
        target[2, 3] -= 0.04
        op.drag(GIZMO, [target])  # while the flood is still being read
        op.wait_for(lambda: np.linalg.norm(op.pose(FLANGE)[:3, 3] - target[:3, 3]) < 1e-3, 5)
        op.press("Reset to home")
        settled(op, FLANGE)
        op.press("Release control")
        assert flood.connected  # rate-limited, not disconnected
    assert "dropped gizmo messages over the rate" in roles_server.output


def test_malformed_messages_disconnect(roles_server):
    with Client.connect(roles_server.url) as bad:
        bad.wait_for_scene()
        with pytest.raises(ClientError):
            for _ in range(100):
                bad.send({"type": "GuiUpdateMessage", "uuid": "x", "updates": {"value": "x" * 10_000}})
            bad.wait_for(lambda: False, 5)
        assert bad.close_code == 1008, bad.close_reason
    with Client.connect(roles_server.url) as huge:
        huge.wait_for_scene()
        with pytest.raises(ClientError):
            huge.send({"type": "GuiUpdateMessage", "uuid": "x", "updates": {"value": "x" * 70_000}})
            huge.wait_for(lambda: False, 5)
        assert huge.close_code == 1009  # over the 64 KiB message size limit


# --------------------------------------------------------------------------- a real browser
DELTA = "/robots/minidelta"
DELTA_GIZMO = f"{DELTA}/gizmos/30"
DELTA_PLATFORM = f"{DELTA}/links/30"


@pytest.fixture(scope="module")
def browser():
    yield from B.browser_session(("--disable-gpu",))


@pytest.fixture(scope="module")
def delta_server():
    srv = ServerProcess([ROBOTS / "minidelta.raff"], cwd=REPO, extra_args=["--token", TOKEN])
    try:
        yield srv
    finally:
        srv.stop()


def _open(browser, url: str):
    # a small page: software WebGL redraws every pixel at each pointer move of a drag (~1.7 s a
    # move at 1280x800, ~0.9 s at 800x500), and these tests only aim at the gizmo
    pg = browser.new_page(viewport={"width": 800, "height": 500})
    pg.camera = B.ViewerCamera(pg)
    pg.goto(url)
    pg.get_by_text("Reset to home").first.wait_for(timeout=30_000)
    pg.locator("canvas").first.wait_for(timeout=30_000)
    try:
        pg.locator(".mantine-Notification-closeButton").first.click(timeout=4000)
    except Exception:
        pass
    return pg


def _drag_gizmo(pg, c: Client) -> None:
    g = c.pose(DELTA_GIZMO)
    scale = float(c.node(DELTA_GIZMO).props["scale"])
    grip = B.gizmo_arrow_grip(g, scale, axis=0)
    left, top, w, h = pg.eval_on_selector(
        "canvas", "c => { const r = c.getBoundingClientRect(); return [r.left, r.top, r.width, r.height]; }")
    pg.camera.wait_stable()
    x0, y0 = pg.camera.project(grip, w, h)
    x1, y1 = pg.camera.project(grip + 0.04 * g[:3, 0], w, h)
    B.mouse_drag(pg, (left + x0, top + y0), (left + x1, top + y1), steps=10, dt=0.04)


@pytest.mark.browser
def test_browser_viewer_page_is_view_only(browser, delta_server):
    with Client.connect(delta_server.url) as watcher:
        watcher.wait_for_scene()
        settled(watcher, DELTA_PLATFORM)
        p0 = watcher.pose(DELTA_PLATFORM)
        pg = _open(browser, delta_server.url)
        try:
            pg.wait_for_function("() => document.body.innerText.includes('View only.')", timeout=30_000)
            reset = pg.get_by_role("button", name="Reset to home")
            take = pg.get_by_role("button", name="Take control")
            deadline = time.monotonic() + 10
            while not (reset.is_disabled() and take.is_disabled()) and time.monotonic() < deadline:
                time.sleep(0.2)
            assert reset.is_disabled() and take.is_disabled()
            # the page may move its own gizmo: the platform does not move. (That the server
            # receives and ignores a viewer's drags is shown message by message, 200 times, by
            # test_without_token_200_attempts_change_nothing; a software-rendered drag may miss the
            # gizmo's grip, so it is not what this test relies on.)
            _drag_gizmo(pg, watcher)
            time.sleep(1.0)
            assert np.array_equal(watcher.pose(DELTA_PLATFORM), p0)
        finally:
            pg.close()


@pytest.mark.browser
def test_browser_operator_url_drags(browser, delta_server):
    from cinegen_app.scene.access.roles import operator_url

    with Client.connect(delta_server.url) as watcher:
        watcher.wait_for_scene()
        settled(watcher, DELTA_PLATFORM)
        p0 = watcher.pose(DELTA_PLATFORM)
        g = watcher.pose(DELTA_GIZMO)
        pg = _open(browser, operator_url(delta_server.url + "/", TOKEN))
        try:
            time.sleep(1.0)
            assert "View only." not in pg.inner_text("body")
            assert not pg.get_by_role("button", name="Reset to home").is_disabled()
            def followed() -> bool:
                return float((watcher.pose(DELTA_PLATFORM)[:3, 3] - p0[:3, 3]) @ g[:3, 0]) > 0.02

            # a headless drag sometimes starts beside the arrow's grip (the page's camera still
            # settling): drag again, up to three times, until the platform follows
            for _ in range(3):
                B.close_notifications(pg)  # a late toast over the scene would take the drag
                _drag_gizmo(pg, watcher)
                try:
                    watcher.wait_for(followed, timeout=5, what="the platform to follow the operator's drag")
                    break
                except ClientError:
                    continue
            moved = float((watcher.pose(DELTA_PLATFORM)[:3, 3] - p0[:3, 3]) @ g[:3, 0])
            assert followed(), (f"the platform did not follow three operator drags (moved {moved * 1e3:.1f} mm); "
                                f"server: {list(delta_server.lines)[-15:]}")
            pg.get_by_role("button", name="Reset to home").click()
        finally:
            pg.close()


def test_share_needs_a_token():
    import subprocess
    import sys

    p = subprocess.run([sys.executable, "-m", "cinegen_app.cli", "serve", str(ROBOTS / "fourbar.raff"), "--share",
                        "--port", "0"], cwd=REPO, capture_output=True, text=True, timeout=120)
    assert p.returncode == 2
    assert "--share" in p.stderr and "--token" in p.stderr
    p = subprocess.run([sys.executable, "-m", "cinegen_app.cli", "serve", str(ROBOTS / "fourbar.raff"),
                        "--token", "no spaces allowed"], cwd=REPO, capture_output=True, text=True, timeout=120)
    assert p.returncode == 2 and "--token: a token is 8 to 256 characters" in p.stderr
