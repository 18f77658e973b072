"""Make docs/screenshot.png: the MiniDelta in Chromium, mid-drag of its platform gizmo.

    .venv/bin/python tests/e2e/make_screenshot.py [--out docs/screenshot.png]

Starts `cinegen serve robots/minidelta.raff` on a free port, opens it in Debian's Chromium (software
WebGL), zooms in with the mouse wheel, grabs the platform gizmo's x arrow with the real mouse (aimed by
projecting it with the camera the page reports), and takes the screenshot halfway through the drag.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
REPO = HERE.parents[1]
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(REPO))

import browser_helpers as B  # noqa: E402

from cinegen_app.client import Client  # noqa: E402
from cinegen_app.library import robots_dir  # noqa: E402
from cinegen_app.testing import ServerProcess  # noqa: E402

GIZMO = "/robots/minidelta/gizmos/30"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(REPO / "docs" / "screenshot.png"))
    ap.add_argument("--width", type=int, default=1400)
    ap.add_argument("--height", type=int, default=850)
    ap.add_argument("--orbit", type=float, default=0.0, help="pixels of upward orbit drag before the shot")
    ap.add_argument("--zoom", type=int, default=0, help="mouse-wheel clicks towards the robot")
    args = ap.parse_args(argv)
    reason = B.chromium_missing_reason()
    if reason:
        print(reason, file=sys.stderr)
        return 1
    from playwright.sync_api import sync_playwright

    with ServerProcess([robots_dir() / "minidelta.raff"], cwd=REPO) as srv, Client.connect(srv.url) as c, sync_playwright() as p:
        c.wait_for_scene()
        browser = B.launch(p)
        try:
            page = browser.new_page(viewport={"width": args.width, "height": args.height})
            cam = B.ViewerCamera(page)
            B.open_app(page, srv.url)
            # orbit down a little (drag on the empty background: the Delta hangs below its base), then zoom
            page.mouse.move(200, args.height - 150)
            page.mouse.down()
            for i in range(1, 11):
                page.mouse.move(200 + 4 * i, args.height - 150 - args.orbit * i / 10)
                time.sleep(0.03)
            page.mouse.up()
            B.zoom(page, cam, (0.0, 0.0, -0.25), clicks=args.zoom)
            left, top, w, h = page.eval_on_selector(
                "canvas", "c => { const r = c.getBoundingClientRect(); return [r.left, r.top, r.width, r.height]; }")
            g = c.pose(GIZMO)
            grip = B.gizmo_arrow_grip(g, float(c.node(GIZMO).props["scale"]), axis=0)
            px = lambda q: tuple(np.add((left, top), cam.project(q, w, h)))  # noqa: E731
            start, end = px(grip), px(grip + 0.06 * g[:3, 0])
            p0 = c.pose("/robots/minidelta/links/30")[:3, 3]
            page.mouse.move(*start)
            time.sleep(0.1)
            page.mouse.down()
            for i in range(1, 13):
                page.mouse.move(start[0] + (end[0] - start[0]) * i / 20, start[1] + (end[1] - start[1]) * i / 20)
                time.sleep(0.05)
            time.sleep(0.8)  # let the robot and the 5 Hz GUI catch up, button still down
            page.screenshot(path=args.out)
            page.mouse.up()
            moved = np.linalg.norm(c.pose("/robots/minidelta/links/30")[:3, 3] - p0)
        finally:
            browser.close()
    print(f"wrote {args.out} (platform moved {moved * 1e3:.1f} mm during the drag)")
    return 0 if moved > 0.005 else 1


if __name__ == "__main__":
    sys.exit(main())
