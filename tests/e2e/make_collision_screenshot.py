"""Make docs/collision.png: the Panda pressed onto the table box, collision shapes shown, the closest pair and its distance.

    .venv/bin/python tests/e2e/make_collision_screenshot.py [--out docs/collision.png]

Starts `cinegen serve robots/panda-table.raff`, ticks "Show collision shapes" and drags the flange
gizmo down into the box with the headless client, then opens the page in Debian's Chromium
(software WebGL), zooms towards the hand and takes the screenshot.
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

GIZMO = "/robots/panda/gizmos/8"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(REPO / "docs" / "collision.png"))
    ap.add_argument("--width", type=int, default=1400)
    ap.add_argument("--height", type=int, default=850)
    ap.add_argument("--zoom", type=int, default=3, help="mouse-wheel clicks towards the hand")
    args = ap.parse_args(argv)
    reason = B.chromium_missing_reason()
    if reason:
        print(reason, file=sys.stderr)
        return 1
    from playwright.sync_api import sync_playwright

    with ServerProcess([robots_dir() / "panda-table.raff"], cwd=REPO) as srv, Client.connect(srv.url) as c, \
            sync_playwright() as p:
        c.wait_for_scene()
        c.set_value("Show collision shapes", True)
        start = c.pose(GIZMO)
        c.drag_start(GIZMO)
        for i in range(60):
            P = start.copy()
            P[2, 3] -= 0.005 * (i + 1)
            P[0, 3] += 0.0015 * (i + 1)
            c.drag_update(GIZMO, P)
            time.sleep(0.03)
        time.sleep(1.0)
        label = c.node("/robots/panda/collision/closest/label")
        browser = B.launch(p)
        try:
            page = browser.new_page(viewport={"width": args.width, "height": args.height})
            cam = B.ViewerCamera(page)
            B.open_app(page, srv.url)
            hand = c.pose("/robots/panda/links/9")[:3, 3]
            if args.zoom:
                B.zoom(page, cam, tuple(hand), clicks=args.zoom)
            time.sleep(1.5)
            page.screenshot(path=args.out)
        finally:
            browser.close()
        c.drag_end(GIZMO)
    print(f"wrote {args.out} (closest pair {label.props.get('text')!r}, shown: {label.visible})")
    return 0 if label.visible else 1


if __name__ == "__main__":
    sys.exit(main())
