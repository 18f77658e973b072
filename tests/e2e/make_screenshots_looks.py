"""Make docs/plates_minidelta.png, docs/plates_stewart.png and docs/plots.png in Chromium.

    .venv/bin/python tests/e2e/make_screenshots_looks.py [--out-dir docs] [--only minidelta,stewart,plots]

Each shot starts `cinegen serve FILE` on a free port, moves the robot with the headless client
(a platform drag, or the Panda's hand in a circle so the charts have something to show), opens
the page in Debian's Chromium (software WebGL) and takes the screenshot: the MiniDelta and the
Stewart platform with their plates (and the Delta's parallelogram bars), the Panda with its
Plots panel scrolled into view.
"""

from __future__ import annotations

import argparse
import math
import sys
import threading
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
REPO = HERE.parents[1]
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(REPO))

import browser_helpers as B  # noqa: E402

from cinegen_app.client import Client  # noqa: E402
from cinegen_app.testing import ServerProcess  # noqa: E402
from cinegen_app.scene.charts.plots import CHART_TITLES  # noqa: E402


def _drag(c: Client, giz: str, offset, turn_deg: float = 0.0, steps: int = 20) -> None:
    start = c.pose(giz)
    poses = []
    for k in range(1, steps + 1):
        s = k / steps
        T = start.copy()
        T[:3, 3] += np.asarray(offset) * s
        a = math.radians(turn_deg) * s
        R = np.array([[1, 0, 0], [0, math.cos(a), -math.sin(a)], [0, math.sin(a), math.cos(a)]])
        T[:3, :3] = start[:3, :3] @ R
        poses.append(T)
    c.drag(giz, poses, interval=0.03)


def _circle(c: Client, giz: str, stop: threading.Event, radius: float = 0.06) -> None:
    start = c.pose(giz)
    c.drag_start(giz)
    t0 = time.monotonic()
    try:
        while not stop.is_set():
            a = 2 * math.pi * (time.monotonic() - t0) / 4.0
            T = start.copy()
            T[:3, 3] += radius * np.array([0.0, math.sin(a), 1.0 - math.cos(a)])
            c.drag_update(giz, T, strict=False)
            time.sleep(0.03)
    finally:
        c.drag_end(giz)


def _close_notification(page) -> None:
    try:
        page.locator(".mantine-Notification-closeButton").first.click(timeout=3000)
    except Exception:
        pass


def _orbit(page, height: int, up: float) -> None:
    """Drag on the empty background: the camera orbits to look from higher up."""
    page.mouse.move(150, height - 120)
    page.mouse.down()
    for i in range(1, 11):
        page.mouse.move(150 + 3 * i, height - 120 + up * i / 10)
        time.sleep(0.03)
    page.mouse.up()


def shot_robot(p, file: str, giz: str, offset, turn: float, out: Path, size, orbit: float = 0.0,
               zoom: int = 0) -> None:
    with ServerProcess([REPO / "robots" / file], cwd=REPO) as srv, Client.connect(srv.url) as c:
        c.wait_for_scene()
        _drag(c, giz, offset, turn)
        node = giz.rsplit("/", 1)[1]
        c.press(f"remove {node}")  # the gizmo would hide the platform plate
        browser = B.launch(p)
        try:
            page = browser.new_page(viewport={"width": size[0], "height": size[1]})
            cam = B.ViewerCamera(page)
            B.open_app(page, srv.url)
            if orbit:
                _orbit(page, size[1], orbit)
            if zoom:  # towards the platform (the node the gizmo drove)
                B.zoom(page, cam, c.pose(giz.replace("/gizmos/", "/links/"))[:3, 3], clicks=zoom)
            time.sleep(2.0)
            _close_notification(page)
            time.sleep(0.5)
            page.screenshot(path=str(out))
        finally:
            browser.close()
    print(f"wrote {out}")


def shot_plots(p, out: Path, size) -> None:
    with ServerProcess([REPO / "robots" / "panda.raff"], cwd=REPO) as srv, Client.connect(srv.url) as c:
        c.wait_for_scene()
        stop = threading.Event()
        mover = threading.Thread(target=_circle, args=(c, "/robots/panda/gizmos/8", stop), daemon=True)
        mover.start()
        browser = B.launch(p)
        try:
            page = browser.new_page(viewport={"width": size[0], "height": size[1]})
            B.open_app(page, srv.url)
            c.set_value("Plot velocities", True)
            page.get_by_role("tab", name="Plots").click()  # the charts have a tab of their own
            time.sleep(6.0)  # let the charts fill a good part of their window
            _close_notification(page)
            page.get_by_text(CHART_TITLES["velocities"], exact=True).first.scroll_into_view_if_needed()
            time.sleep(0.5)
            page.screenshot(path=str(out))
        finally:
            stop.set()
            mover.join(timeout=2.0)
            browser.close()
    print(f"wrote {out}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out-dir", default=str(REPO / "docs"))
    ap.add_argument("--only", default="minidelta,stewart,plots")
    args = ap.parse_args(argv)
    reason = B.chromium_missing_reason()
    if reason:
        print(reason, file=sys.stderr)
        return 1
    from playwright.sync_api import sync_playwright

    out = Path(args.out_dir)
    which = set(args.only.split(","))
    with sync_playwright() as p:
        if "minidelta" in which:
            shot_robot(p, "minidelta.raff", "/robots/minidelta/gizmos/30", [0.04, 0.03, 0.02], 0.0,
                       out / "plates_minidelta.png", (1400, 850), orbit=30.0, zoom=3)
        if "stewart" in which:
            shot_robot(p, "stewart.raff", "/robots/stewart/gizmos/70", [0.03, 0.0, 0.02], 12.0,
                       out / "plates_stewart.png", (1400, 850), orbit=120.0)
        if "plots" in which:
            shot_plots(p, out / "plots.png", (1400, 1000))
    return 0


if __name__ == "__main__":
    sys.exit(main())
