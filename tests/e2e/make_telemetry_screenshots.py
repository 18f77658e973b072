"""Make docs/colour-by-temperature.png and docs/prediction.png from the real served app in Chromium.

    .venv/bin/python tests/e2e/make_telemetry_screenshots.py [--out docs]

Starts `cinegen robot-sim robots/panda.raff --latency 0.25 --thermal-time 0.5` (a round trip of
0.5 s; joint 4 holds the forearm at home and warms up) and `cinegen serve robots/panda.raff
--driver zenoh`, opens the app in Debian's Chromium (software WebGL, 800x500) and takes:

- colour-by-temperature.png: Colour by → temperature, thresholds off: joint 4's link warm, the
  others cool;
- prediction.png: Enable motion and Show prediction on, the flange dragged 200 mm by the
  headless client: the commanded robot, the green predicted robot half a second behind it, the
  measured ghost a round trip behind that.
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
W, H = 800, 500


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(REPO / "docs"))
    args = ap.parse_args(argv)
    reason = B.chromium_missing_reason()
    if reason:
        print(reason, file=sys.stderr)
        return 1
    from playwright.sync_api import sync_playwright

    out = Path(args.out)
    with B.linked_panda(["--latency", "0.25", "--thermal-time", "0.5"], REPO) as (srv, c), sync_playwright() as p:
        browser = B.launch(p)
        try:
            page = browser.new_page(viewport={"width": W, "height": H})
            cam = B.ViewerCamera(page)
            B.open_app(page, srv.url, timeout_ms=120_000)
            cam.wait_stable(quiet=1.0, timeout=30)
            base = c.pose("/robots/panda/base")[:3, 3]
            page.mouse.move(220, H / 2)
            for _ in range(12):
                if np.linalg.norm(np.asarray(cam.wait_stable()["position"]) - base) > 1.25:
                    break
                page.mouse.wheel(0, 200)
            # the Robot link tab: Colour by, Show prediction and the link's status in the panel
            page.get_by_role("tab", name="Robot link").click(timeout=60_000)
            page.get_by_text("Colour by", exact=True).first.wait_for(state="visible", timeout=60_000)
            c.set_value("Colour by", "temperature")
            c.set_value("warn", 0.0)
            c.set_value("alarm", 0.0)
            B.stable_screenshot(page, at_least=2.0, region=slice(0, W - 360),
                                path=out / "colour-by-temperature.png")
            c.set_value("Colour by", "none")
            c.set_value("Show prediction", True)
            c.set_value("Enable motion", True)
            time.sleep(1.0)
            th = B.drag_in_background(c, GIZMO, [0.0, 0.20, -0.05], 60)  # the client drags, the browser looks
            time.sleep(2.2)
            page.screenshot(path=str(out / "prediction.png"))
            th.join()
            c.press("Stop")
            time.sleep(0.5)
        finally:
            browser.close()
    print(f"wrote {out / 'colour-by-temperature.png'} and {out / 'prediction.png'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
