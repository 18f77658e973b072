"""Publish: a static folder (index, viser client, .viser) that Chromium plays from http.server."""

from __future__ import annotations

import socket
import subprocess
import sys
import time

import numpy as np
import pytest

import browser_helpers as B

from cinegen_app.record.demo import record_demo
from cinegen_app.scene.replay.static_page import publish, viser_client_build


@pytest.fixture(scope="module")
def published(tmp_path_factory):
    d = tmp_path_factory.mktemp("pub")
    mcap = record_demo(d / "rec", seconds=3.0, rate_hz=25.0)
    index = publish(mcap, d / "site")
    return mcap, index


def test_folder_is_self_contained(published):
    mcap, index = published
    site = index.parent
    assert {p.name for p in site.iterdir()} >= {"index.html", "style.css", "logo.svg", "viewer", f"{mcap.stem}.viser"}
    # the viewer is viser's client build, byte for byte
    build = viser_client_build()
    for f in build.rglob("*"):
        if f.is_file():
            assert (site / "viewer" / f.relative_to(build)).read_bytes() == f.read_bytes()
    page = index.read_text()
    assert "{{" not in page and f'"{mcap.stem}.viser"' in page and "playbackPath" in page
    assert (site / f"{mcap.stem}.viser").stat().st_size > 1000  # played in the browser test below


def _free_port() -> int:
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


READY_S = 120.0  # s: readiness bound of the page (server listening, canvas, file loaded)


@pytest.mark.browser
def test_static_page_plays_in_chromium(published):
    B.require_chromium()
    from playwright.sync_api import sync_playwright

    _, index = published
    port = _free_port()
    srv = subprocess.Popen([sys.executable, "-m", "http.server", str(port), "--bind", "127.0.0.1",
                            "-d", str(index.parent)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        with sync_playwright() as p:
            browser = B.launch(p)
            page = browser.new_page(viewport={"width": 900, "height": 640})
            logs: list[str] = []
            page.on("console", lambda m: logs.append(m.text))
            # the static server needs a moment to listen, Chromium to draw: readiness waits, each
            # ending as soon as it is there, bounded far above what a loaded machine needs
            deadline = time.monotonic() + READY_S
            while True:
                try:
                    page.goto(f"http://127.0.0.1:{port}/index.html")
                    break
                except Exception:
                    if time.monotonic() > deadline:
                        raise
                    time.sleep(0.1)
            frame = page.frame_locator("#viewer")
            canvas = frame.locator("canvas").first
            canvas.wait_for(timeout=READY_S * 1000)
            deadline = time.monotonic() + READY_S
            while not any("File loaded" in m for m in logs) and time.monotonic() < deadline:
                time.sleep(0.2)
            assert any("File loaded" in m for m in logs), logs
            time.sleep(1.5)
            a = B.screenshot_array(canvas)
            time.sleep(0.8)
            b = B.screenshot_array(canvas)
            browser.close()
    finally:
        srv.terminate()
        srv.wait(5)
    # drawn: the robot's saturated link colours, not only the white background and grey grid
    sat = a.max(axis=2) - a.min(axis=2)
    assert (sat > 60).mean() > 0.01
    # moving: the two frames differ in a visible share of pixels
    changed = (np.abs(a - b).max(axis=2) > 30).mean()
    assert changed > 0.002, changed
