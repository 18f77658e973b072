"""Make docs/tasks.png: the pick-and-place of docs/tasks.md checked and previewed in the app.

    .venv/bin/python tests/e2e/make_task_screenshot.py [--out docs/tasks.png]

Starts `cinegen serve robots/panda-table.raff --task robots/tasks/panda-pick.task.json`, opens
the Task folder in Debian's Chromium (software WebGL), presses Check and Preview and takes the
screenshot while the hand is down at the box (the tool path drawn in blue).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
REPO = HERE.parents[1]
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(REPO))

import browser_helpers as B  # noqa: E402

from cinegen_app.client import Client  # noqa: E402
from cinegen_app.testing import ServerProcess  # noqa: E402

HAND = "/robots/panda/links/9"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(REPO / "docs" / "tasks.png"))
    ap.add_argument("--width", type=int, default=800)
    ap.add_argument("--height", type=int, default=500)
    ap.add_argument("--zoom", type=int, default=2, help="mouse-wheel clicks towards the hand")
    args = ap.parse_args(argv)
    reason = B.chromium_missing_reason()
    if reason:
        print(reason, file=sys.stderr)
        return 1
    from playwright.sync_api import sync_playwright

    task = REPO / "robots" / "tasks" / "panda-pick.task.json"
    with ServerProcess([REPO / "robots" / "panda-table.raff"], cwd=REPO, extra_args=["--task", str(task)]) as srv, \
            Client.connect(srv.url) as c, sync_playwright() as p:
        c.wait_for_scene()
        browser = B.launch(p)
        page = browser.new_page(viewport={"width": args.width, "height": args.height})
        cam = B.ViewerCamera(page)
        B.open_app(page, srv.url, timeout_ms=120_000)
        B.close_notifications(page)
        folder = page.get_by_text("Task", exact=True).first
        folder.scroll_into_view_if_needed(timeout=60_000)
        folder.click(timeout=60_000)
        c.press("Check")
        page.get_by_text("feasible, cycle time").first.wait_for(timeout=60_000)
        start = c.pose(HAND)[2, 3]
        c.press("Pause")  # nothing plays yet: no effect
        c.press("Preview")
        c.wait_for(lambda: c.pose(HAND)[2, 3] < start - 0.12, timeout=30, what="the hand down at the box")
        c.press("Pause")  # hold the preview there for the picture
        page.mouse.click(args.width - 35, 35)  # fold the control panel (its "-" icon) off the scene
        if args.zoom:
            B.zoom(page, cam, tuple(c.pose(HAND)[:3, 3]), clicks=args.zoom)
        B.stable_screenshot(page, at_least=1.0, path=args.out)
        c.press("Pause")
        browser.close()
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
