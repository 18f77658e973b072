"""Colour by → temperature in Chromium: `cinegen robot-sim` reports a hot joint (the one holding the
largest gravity load), `cinegen serve --driver zenoh` colours its link toward the warm end of
viridis and the others toward the cool end; the pixels say so.

Truths: where the hot link's body is on the screen (its vertices, as the client received them,
placed with its published pose and projected with the camera the page reports), and the ends of
matplotlib's viridis (dark violet, yellow)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import browser_helpers as B
from cinegen_app.client import Client
from cinegen_app.kinematics import Kinematics
from cinegen_app.raff.parser import load_raff
from cinegen_app.robot.limits import joint_limits
from cinegen_app.robot.sim_model import gravity_load
from cinegen_app.testing import ServerProcess, free_port

pytestmark = [pytest.mark.browser, pytest.mark.e2e]

REPO = Path(__file__).resolve().parents[2]
SHOTS = Path(os.environ["CINEGEN_SHOTS"]) if os.environ.get("CINEGEN_SHOTS") else None  # where to keep the shot
PANDA = REPO / "robots" / "panda.raff"
W, H = 800, 500
PANEL = 360  # px: viser's control panel on the right
VIEW = (slice(0, H - 60), slice(60, W - PANEL))  # the 3D view, without the panel and the axes widget


def _view(img):
    out = np.zeros(img.shape[:2], dtype=bool)
    out[VIEW] = True
    return out


def hue_sat(img):
    """Hue (deg) and saturation (HSV) per pixel."""
    x = img.astype(float) / 255.0
    mx, mn = x.max(axis=2), x.min(axis=2)
    d = np.where(mx > mn, mx - mn, 1.0)
    r, g, b = x[..., 0], x[..., 1], x[..., 2]
    h = np.where(mx == r, ((g - b) / d) % 6, np.where(mx == g, (b - r) / d + 2, (r - g) / d + 4)) * 60.0
    return h, np.where(mx > 0, (mx - mn) / np.where(mx > 0, mx, 1.0), 0.0)


def warm(img):  # viridis' top (yellow to yellow-green, hue 50-100 deg)
    h, s = hue_sat(img)
    return _view(img) & (h >= 45) & (h <= 115) & (s > 0.2)


def cool(img):  # viridis' bottom (violet to deep blue, hue 230-300 deg)
    h, s = hue_sat(img)
    return _view(img) & (h >= 230) & (h <= 300) & (s > 0.3)


@pytest.fixture(scope="module")
def rig():
    robot = load_raff(PANDA).robots["panda"]
    kin = Kinematics(robot)
    limits = joint_limits(robot, kin)
    ep = f"tcp/127.0.0.1:{free_port()}"
    env = dict(os.environ, PYTHONPATH=str(REPO), NUMBA_NUM_THREADS="1")
    sim = subprocess.Popen([sys.executable, "-m", "cinegen_app.cli", "robot-sim", str(PANDA), "--latency", "0.05",
                            "--thermal-time", "0.3", "--zenoh-listen", ep], env=env, stdout=subprocess.DEVNULL)
    try:
        with ServerProcess([PANDA], cwd=REPO, extra_args=["--driver", "zenoh", "--zenoh-connect", ep]) as srv, \
                Client.connect(srv.url) as c:
            c.wait_for_scene()
            c.wait_for(lambda: any("link ok" in t for t in c.gui_texts()), timeout=30, what="link ok")
            yield dict(kin=kin, limits=limits, c=c, srv=srv)
    finally:
        sim.send_signal(signal.SIGINT)
        try:
            sim.wait(10)
        except subprocess.TimeoutExpired:
            sim.kill()
            sim.wait()


@pytest.fixture(scope="module")
def browser():
    yield from B.browser_session()


def body_box(c, cam, nid):
    """Screen box (x0, y0, x1, y1) of link nid's generated geometry (body and joint cylinder)."""
    pts = []
    for part in ("body", "joint"):
        name = f"/robots/panda/links/{nid}/geom/{part}"
        if not c.has_node(name):
            continue
        v = c.node(name).props["vertices"]
        v = (np.frombuffer(v, dtype=np.float32) if isinstance(v, (bytes, bytearray))
             else np.asarray(v, dtype=float)).reshape(-1, 3)
        T = c.pose(name)
        pts.append((T[:3, :3] @ v.T).T + T[:3, 3])
    pts = np.vstack(pts)
    px = np.array([cam.project(p, W, H) for p in pts])
    return px[:, 0].min(), px[:, 1].min(), px[:, 0].max(), px[:, 1].max()


def test_hot_joint_turns_its_link_warm(rig, browser):
    c, kin = rig["c"], rig["kin"]
    page = browser.new_page(viewport={"width": W, "height": H})
    try:
        cam = B.ViewerCamera(page)
        B.open_app(page, rig["srv"].url, timeout_ms=120_000)  # software WebGL on a busy machine is slow
        cam.wait_stable()
        base = c.pose("/robots/panda/base")[:3, 3]
        B.close_notifications(page)
        cam.wait_stable(quiet=1.0, timeout=30)
        page.mouse.move((W - PANEL) / 2, H / 2)  # zoom out (as a user would) until the whole arm is in view
        for _ in range(12):
            if np.linalg.norm(np.asarray(cam.wait_stable()["position"]) - base) > 1.25:
                break
            page.mouse.wheel(0, 200)
        before = B.stable_screenshot(page, region=VIEW[1], path=SHOTS and SHOTS / "before.png")

        def changed(img):  # pixels of the view that changed (not the gizmo nor the grid)
            return _view(img) & (np.abs(img - before).max(axis=2) > 40)

        c.wait_for(lambda: "temperature" in (c.gui("Colour by").props.get("options") or ()), timeout=10)
        c.set_value("Colour by", "temperature")
        c.set_value("warn", 0.0)  # thresholds off: the colour map itself
        c.set_value("alarm", 0.0)
        q = kin.home()
        hot = int(np.argmax(np.abs(gravity_load(kin)(q))))  # the sim's hottest joint at home
        nid = kin.joints[hot]
        img = B.stable_screenshot(page, at_least=1.5, region=VIEW[1], path=SHOTS and SHOTS / "colour-by-temperature.png")
        cam.wait_stable()
        x0, y0, x1, y1 = body_box(c, cam, nid)
        assert changed(img).sum() > 300
        ys, xs = np.nonzero(warm(img) & changed(img))
        assert xs.size > 60, f"{xs.size} warm pixels"
        inside = (xs >= x0 - 6) & (xs <= x1 + 6) & (ys >= y0 - 6) & (ys <= y1 + 6)
        assert inside.mean() > 0.8, (inside.mean(), (x0, y0, x1, y1))  # the warm pixels are the hot link's
        ys, xs = np.nonzero(cool(img) & changed(img))
        assert xs.size > 200  # the other links: the cool end
        inside = (xs >= x0) & (xs <= x1) & (ys >= y0) & (ys <= y1)
        assert inside.mean() < 0.2
        # an alarm below the hot joint's temperature: that link turns red
        c.set_value("alarm", 40.0)
        img = B.stable_screenshot(page, at_least=1.0, region=VIEW[1], path=SHOTS and SHOTS / "alarm.png")
        h, sat = hue_sat(img)
        ys, xs = np.nonzero(changed(img) & ((h < 15) | (h > 345)) & (sat > 0.35))
        assert xs.size > 60, xs.size
        assert ((xs >= x0 - 6) & (xs <= x1 + 6) & (ys >= y0 - 6) & (ys <= y1 + 6)).mean() > 0.8
        assert (warm(img) & changed(img)).sum() < 30
        c.set_value("Colour by", "none")
        img = B.stable_screenshot(page, at_least=1.0, region=VIEW[1])
        # its own colours again: none of the map's colours nor the alarm red left on the links
        h, sat = hue_sat(img)
        assert (warm(img) & changed(img)).sum() < 30
        assert (cool(img) & changed(img)).sum() < 30
        assert (changed(img) & ((h < 15) | (h > 345)) & (sat > 0.35)).sum() < 30
        assert changed(img).sum() < 1000  # (a redraw of the view's edges may differ by a few hundred)
    finally:
        page.close()
