"""A real browser (Debian Chromium through Playwright, software WebGL) against `cinegen serve
robots/minidelta.raff`.

Truths: pixels (the robot region of the canvas changes when the robot's geometry is hidden, a far
region does not), the pinhole projection of scene points with the camera the page reports to the server (its
ViewerCameraMessages, read off the websocket), what the
server publishes to an independent headless client (the browser's drag reaches the server, which
broadcasts the gizmo and moves the robot), and the DOM text of the GUI panel.
"""

from __future__ import annotations

import time

import numpy as np
import pytest

import browser_helpers as B

from cinegen_app.client import Client

pytestmark = [pytest.mark.browser, pytest.mark.e2e]

ROOT = "/robots/minidelta"
GIZMO = f"{ROOT}/gizmos/30"
PLATFORM = f"{ROOT}/links/30"
W, H = 1280, 800


@pytest.fixture(scope="module")
def browser():
    yield from B.browser_session()


@pytest.fixture(scope="module")
def page(browser, minidelta_server):
    pg = browser.new_page(viewport={"width": W, "height": H})
    pg.camera = B.ViewerCamera(pg)  # what the page reports to the server
    B.open_app(pg, minidelta_server.url)
    # the app frames the robot itself on connect (server.initial_camera): no zoom needed to aim
    yield pg
    pg.close()


@pytest.fixture(scope="module")
def client(minidelta_server):
    with Client.connect(minidelta_server.url) as c:
        c.wait_for_scene()
        yield c


def _canvas_box(page) -> tuple[float, float, float, float]:
    return tuple(page.eval_on_selector("canvas", "c => { const r = c.getBoundingClientRect(); return [r.left, r.top, r.width, r.height]; }"))


def _px(page, p) -> tuple[float, float]:
    left, top, w, h = _canvas_box(page)
    x, y = page.camera.project(p, w, h)
    return left + x, top + y


def test_gui_panel_shows_joint_table_and_singularity_bar(page, client):
    """The panel renders the joint table (one row per joint of the file: 15, motors marked), the
    singularity bar (a progressbar with a value in 0..100) and its sigma_min / manipulability text
    (the table on the Info tab, the bar on the Safety tab)."""
    page.get_by_role("tab", name="Info").click()
    table = page.locator("table").filter(has_text="revolute").first
    table.wait_for(timeout=10_000)
    text = table.inner_text()
    rows = [r for r in text.splitlines() if "revolute" in r]
    assert len(rows) == 15, text
    assert sum("motor" in r for r in rows) == 3
    page.get_by_role("tab", name="Safety").click()
    bar = page.locator("[role=progressbar]:visible").first
    bar.wait_for(timeout=10_000)
    value = float(bar.get_attribute("aria-valuenow"))
    assert 0.0 <= value <= 100.0
    assert page.get_by_text("σ_min").first.is_visible()
    assert page.get_by_text("manipulability").first.is_visible()
    assert page.get_by_text("Singularity").first.is_visible()
    assert page.get_by_text("Connected").first.is_visible()
    page.get_by_role("tab", name="Drive").click()


def test_canvas_shows_the_robot(page, client, artifacts):
    """WebGL draws the robot: inside the box spanned by the projected link origins, at least 5 % of the
    pixels change when the meshes and generated geometry are hidden (through the GUI), while a strip of
    the canvas far from the robot changes in fewer than 0.5 % of its pixels."""
    client.press("Reset to home")
    shown = B.stable_screenshot(page, 0.8, region=slice(0, 900), path=artifacts / "browser_minidelta.png")
    pts = np.array([_px(page, t[:3, 3]) for n, t in client.poses().items() if n.startswith(f"{ROOT}/links/") and n.count("/") == 4])
    x0, y0 = np.clip(pts.min(axis=0) - 20, 0, [W - 1, H - 1]).astype(int)
    x1, y1 = np.clip(pts.max(axis=0) + 20, 0, [W - 1, H - 1]).astype(int)
    try:
        client.set_value("Show meshes", False)
        client.set_value("Show generated geometry", False)
        hidden = B.stable_screenshot(page, 0.5, region=slice(0, 900),
                                     path=artifacts / "browser_minidelta_hidden.png")
    finally:
        client.set_value("Show meshes", True)
        client.set_value("Show generated geometry", True)
    diff = np.abs(shown - hidden).max(axis=2) > 30
    robot_frac = diff[y0:y1, x0:x1].mean()
    assert (x1 - x0) > 50 and (y1 - y0) > 50, (x0, y0, x1, y1)
    assert y0 > 40, f"the robot box reaches the top of the canvas ({y0} px): no sky left to compare"
    far = diff[0 : y0 - 20, 0:900]  # sky above the robot box, left of the GUI panel
    assert robot_frac > 0.05, f"only {robot_frac:.1%} of the robot box changed"
    assert far.mean() < 0.005, f"{far.mean():.1%} of a far region changed"
    time.sleep(0.5)


def test_mouse_drag_on_gizmo_moves_the_robot(page, client, artifacts):
    """Press the mouse on the platform gizmo's x arrow (aimed by projecting the arrow with the camera the
    page reported to the server) and drag 40 mm along it: the server receives the browser's drag (an independent client sees
    the gizmo move while the button is down) and the platform's published pose moves along x."""
    # a headless, software-rendered drag sometimes starts beside the arrow's grip or under a late
    # toast: from home again, up to three times, until the server sees the gizmo move
    for _ in range(3):
        client.press("Reset to home")
        time.sleep(0.8)
        B.close_notifications(page)
        g = client.pose(GIZMO)
        scale = float(client.node(GIZMO).props["scale"])
        p0 = client.pose(PLATFORM)
        grip = B.gizmo_arrow_grip(g, scale, axis=0)
        start = _px(page, grip)
        end = _px(page, grip + 0.04 * g[:3, 0])
        k0 = client.pose_updates(GIZMO)
        seen = []

        def on_step(i):
            seen.append(client.pose(GIZMO)[:3, 3].copy())
            if i == 5:
                B.screenshot_array(page, artifacts / "browser_drag_mid.png")

        # 10 moves: each one of a drag costs a software-rendered frame (~1.7 s at this size)
        B.mouse_drag(page, start, end, steps=10, dt=0.04, on_step=on_step)
        moved_gizmo = max(float(np.linalg.norm(s - g[:3, 3])) for s in seen)
        if client.pose_updates(GIZMO) > k0 and moved_gizmo > 0.005:
            break
    assert client.pose_updates(GIZMO) > k0 and moved_gizmo > 0.005, (
        f"the server did not broadcast a browser drag of the gizmo (moved {moved_gizmo * 1e3:.2f} mm); "
        f"aimed at {start} -> {end}"
    )
    client.wait_for(lambda: float((client.pose(PLATFORM)[:3, 3] - p0[:3, 3]) @ g[:3, 0]) > 0.02, timeout=5,
                    what="the platform to move > 20 mm along the dragged axis")
    d = client.pose(PLATFORM)[:3, 3] - p0[:3, 3]
    along = float(d @ g[:3, 0])
    across = float(np.linalg.norm(d - along * g[:3, 0]))
    assert across < 0.5 * along, f"moved {along * 1e3:.1f} mm along the arrow but {across * 1e3:.1f} mm across"
    client.press("Reset to home")
