"""Make docs/urdf-*.png: example-robot-data robots whose meshes are decimated for display, served
and drawn by Chromium (software WebGL), to see that they stay whole.

    .venv/bin/python tests/e2e/make_urdf_screenshots.py [--out docs] [--robots baxter go1 ...]

For each robot: `cinegen serve ITS.urdf` on a free port, the page opened at 800x500 with the app's
initial camera, a screenshot once the picture stopped changing, written as an optimised
palette PNG (docs/urdf-NAME.png).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
REPO = HERE.parents[1]
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(REPO))

import browser_helpers as B  # noqa: E402

from cinegen_app.client import Client  # noqa: E402
from cinegen_app.testing import ServerProcess  # noqa: E402
from cinegen_app.urdf.library import robots_dir  # noqa: E402

#: name -> URDF inside example-robot-data's robots/
ROBOTS = {
    "baxter": "baxter_description/urdf/baxter.urdf",
    "go1": "go1_description/urdf/go1.urdf",
    "b1": "b1_description/urdf/b1.urdf",
    "anymal": "anymal_b_simple_description/robots/anymal.urdf",
    "anymal-c": "anymal_c_simple_description/urdf/anymal.urdf",
    "z1": "z1_description/urdf/z1.urdf",
}


def shoot(browser, name: str, out: Path, width: int, height: int) -> Path:
    from PIL import Image

    path = robots_dir() / ROBOTS[name]
    with ServerProcess([path], startup=600) as srv, Client.connect(srv.url) as c:
        c.wait_for_scene(timeout=600)
        page = browser.new_page(viewport={"width": width, "height": height})
        try:
            B.open_app(page, srv.url, timeout_ms=600_000)
            img = B.stable_screenshot(page, at_least=2.0, timeout=60.0)
        finally:
            page.close()
    target = out / f"urdf-{name}.png"
    pic = Image.fromarray(img.astype("uint8")).quantize(colors=128, method=Image.Quantize.MEDIANCUT)
    pic.save(target, optimize=True)
    return target


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(REPO / "docs"))
    ap.add_argument("--robots", nargs="*", default=list(ROBOTS), choices=list(ROBOTS))
    ap.add_argument("--width", type=int, default=800)
    ap.add_argument("--height", type=int, default=500)
    args = ap.parse_args(argv)
    reason = B.chromium_missing_reason()
    if reason or robots_dir() is None:
        print(reason or "example-robot-data is not installed", file=sys.stderr)
        return 1
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        browser = B.launch(p)
        try:
            for name in args.robots:
                print("wrote", shoot(browser, name, Path(args.out), args.width, args.height), flush=True)
        finally:
            browser.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
