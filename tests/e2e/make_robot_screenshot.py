"""Make docs/robot-link.png: the Panda on a Zenoh robot link, posed away from the measured robot (ghost).

    .venv/bin/python tests/e2e/make_robot_screenshot.py [--out docs/robot-link.png]

Starts `cinegen robot-sim robots/panda.raff --latency 0.3` and `cinegen serve robots/panda.raff
--driver zenoh` on free ports, opens the app in Debian's Chromium (software WebGL), drags the flange
gizmo 220 mm with the headless client while Enable motion is off (a preview: the robot holds) and
takes the screenshot: the measured robot stays behind, translucent and amber, the gap in the panel.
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


GIZMO = "/robots/panda/gizmos/8"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(REPO / "docs" / "robot-link.png"))
    ap.add_argument("--width", type=int, default=1400)
    ap.add_argument("--height", type=int, default=850)
    ap.add_argument("--wait", type=float, default=4.0, help="seconds after the drag started before the shot")
    args = ap.parse_args(argv)
    reason = B.chromium_missing_reason()
    if reason:
        print(reason, file=sys.stderr)
        return 1
    from playwright.sync_api import sync_playwright

    with B.linked_panda(["--latency", "0.3"], REPO) as (srv, c), sync_playwright() as p:
        browser = B.launch(p)
        try:
            page = browser.new_page(viewport={"width": args.width, "height": args.height})
            B.open_app(page, srv.url)
            time.sleep(1.0)
            th = B.drag_in_background(c, GIZMO, [0.0, 0.20, -0.10], 40)  # the client drags, the browser looks
            time.sleep(args.wait)
            page.screenshot(path=args.out)
            gap = np.linalg.norm(c.pose("/robots/panda/links/8")[:3, 3]
                                 - c.pose("/robots/panda/measured/links/8")[:3, 3])
            th.join()
            c.press("Stop")
            time.sleep(0.5)
        finally:
            browser.close()
    print(f"wrote {args.out} (gap commanded-measured {gap * 1e3:.0f} mm at the shot)")
    return 0 if gap > 0.005 else 1


if __name__ == "__main__":
    sys.exit(main())
