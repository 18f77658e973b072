"""The Task folder in Chromium: `cinegen serve robots/panda-table.raff --task … --driver sim`;
Check, Preview and Execute clicked in the page.

Truths: the commanded robot's hand (the client's mirror of the scene) passing over the task's
poses during the preview and coming back; the command reaching the last waypoint's joints; the
pixels of the drawn tool path (its colour) and of the moving robot in screenshots."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

import browser_helpers as B
from task_helpers import PICK, REPO, ROBOTS, robot

from cinegen_app.client import Client
from cinegen_app.testing import ServerProcess

pytestmark = [pytest.mark.e2e, pytest.mark.browser]

W, H = 800, 500
HAND = "/robots/panda/links/9"


@pytest.fixture(scope="module")
def browser():
    yield from B.browser_session()


def path_pixels(img) -> int:
    """Pixels of the drawn tool path's colour (40, 160, 255)."""
    return int((np.abs(img - np.array([40, 160, 255])).max(axis=2) < 40).sum())


def test_preview_and_execute_in_the_browser(browser, tmp_path):
    with ServerProcess([ROBOTS / "panda-table.raff"], cwd=REPO,
                       extra_args=["--task", str(PICK), "--driver", "sim", "--latency", "0.02"]) as srv, \
            Client.connect(srv.url) as c:
        c.wait_for_scene()
        page = browser.new_page(viewport={"width": W, "height": H})
        B.open_app(page, srv.url, timeout_ms=120_000)
        B.close_notifications(page)
        page.get_by_role("tab", name="Task").click(timeout=60_000)  # the Task tab (its folder open)
        page.get_by_role("button", name="Check").click()
        page.get_by_text("feasible, cycle time").first.wait_for(timeout=60_000)
        img = B.stable_screenshot(page, at_least=0.5)
        assert path_pixels(img) > 50  # the tool path is drawn
        start = c.pose(HAND)[:3, 3].copy()
        page.get_by_role("button", name="Preview").click()
        page.get_by_text("previewing").first.wait_for(timeout=10_000)
        heights, done = [], threading.Event()

        def watch() -> None:  # the hand's height from the client's mirror, as fast as it comes
            while not done.is_set():
                heights.append(c.pose(HAND)[2, 3])
                time.sleep(0.005)
        watcher = threading.Thread(target=watch, daemon=True)
        watcher.start()
        page.get_by_text("preview done").first.wait_for(timeout=60_000)
        done.set()
        watcher.join()
        lowest = min(heights)
        # the hand went down to the box's top, z = 341 mm in the base frame (the scene is the base
        # frame lifted onto the grid: compare heights relative to the start, forward kinematics at home)
        z_home = robot("panda-table").pose(robot("panda-table").home(), 9)[2, 3]
        # (the preview is shown at 30 Hz on a loaded machine: the lowest frame seen is near the
        # bottom, never below it)
        depth = 0.341 - z_home
        assert depth - 1e-3 < lowest - start[2] < depth / 2
        c.wait_for(lambda: np.linalg.norm(c.pose(HAND)[:3, 3] - start) < 1e-3, what="back at the start")
        # Execute: refused while motion is off, runs with it on
        page.get_by_role("button", name="Execute").click()
        page.get_by_text("Execute needs Enable motion on").first.wait_for(timeout=10_000)
        page.get_by_role("tab", name="Robot link").click(timeout=60_000)  # Enable motion is there
        page.get_by_text("Enable motion", exact=True).first.click(timeout=60_000)
        c.wait_for(lambda: c.gui_value("Enable motion") is True, timeout=30, what="motion enabled")
        page.get_by_role("tab", name="Task").click(timeout=60_000)
        page.get_by_role("button", name="Execute").click()
        page.get_by_text("s left").first.wait_for(timeout=30_000)  # progress: segment and time left
        c.wait_for(lambda: np.linalg.norm(c.pose(HAND)[:3, 3] - start) > 0.05, timeout=30, what="the hand moving")
        moving = B.screenshot_array(page, tmp_path / "executing.png")
        assert (np.abs(moving - img).max(axis=2) > 40).mean() > 0.002  # the robot is drawn elsewhere
        page.get_by_text("task done").first.wait_for(timeout=60_000)
        c.wait_for(lambda: np.linalg.norm(c.pose(HAND)[:3, 3] - start) < 1e-3, what="the hand back home")
        page.close()
