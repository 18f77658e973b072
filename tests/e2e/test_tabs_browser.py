"""The tabbed panel in a real browser (Debian Chromium, software WebGL) against `cinegen serve
robots/panda.raff --driver sim`: the tab group is on the page, each tab shows its own controls,
the red Stop is visible from every tab; a click on +Z (10 mm step) moves the flange 10 mm and
a click on Undo brings it back.

Truths: the DOM and the pixels of the page (Stop's red in the screenshot of every tab), what the
server publishes to an independent headless client (the flange's pose); Undo clicked on the
page brings the flange back."""

from __future__ import annotations

import io
import os
from pathlib import Path

import numpy as np
import pytest

import browser_helpers as B

from cinegen_app.client import Client
from cinegen_app.testing import ServerProcess

pytestmark = [pytest.mark.browser, pytest.mark.e2e]

REPO = Path(__file__).resolve().parents[2]
PANDA = REPO / "robots" / "panda.raff"
W, H = 800, 500
#: Software WebGL on a shared 2-core machine: a click or a screenshot can wait long for a frame, ms.
SLOW_MS = 120_000
#: A label of each tab's own content (docs/app.md).
TABS = {"Drive": "+Z", "Robot link": "Enable motion", "Safety": "Singularity", "Record": "Record",
        "Plots": "Plots", "Info": "Show frames"}


@pytest.fixture(scope="module")
def browser():
    yield from B.browser_session()


@pytest.fixture(scope="module")
def server():
    with ServerProcess([PANDA], cwd=REPO, extra_args=["--driver", "sim"]) as srv:
        yield srv


def _shot(page, box) -> np.ndarray:
    """The pixels of `box` on the page (RGB)."""
    from PIL import Image
    png = page.screenshot(clip=box, timeout=SLOW_MS)
    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int)


def _red_share(img: np.ndarray) -> float:
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    return float(np.mean((r > 150) & (g < 110) & (b < 110)))


def test_tabs_and_stop_from_every_tab(browser, server):
    page = browser.new_page(viewport={"width": W, "height": H})
    try:
        B.open_app(page, server.url)
        for tab in TABS:
            page.get_by_role("tab", name=tab).wait_for(timeout=20_000)
        stop = page.get_by_role("button", name="Stop", exact=True)
        for tab, label in TABS.items():
            page.get_by_role("tab", name=tab).click(timeout=SLOW_MS)
            page.get_by_text(label, exact=True).first.wait_for(state="visible", timeout=SLOW_MS)
            assert stop.is_visible(), f"Stop hidden on the {tab} tab"
            region = _shot(page, stop.bounding_box())  # the pixels where Stop is
            assert region.size and _red_share(region) > 0.3, f"Stop not drawn red on the {tab} tab"
            if tab == "Drive" and os.environ.get("CINEGEN_SCREENSHOT"):
                B.stable_screenshot(page, path=os.environ["CINEGEN_SCREENSHOT"])
        # the Jog buttons act: a 10 mm step along world +Z
        page.get_by_role("tab", name="Drive").click(timeout=SLOW_MS)
        with Client.connect(server.url) as cl:
            cl.wait_for_scene()
            cl.set_value("Jog step", "10 mm / 10°")
            cl.wait_for(lambda: cl.gui_value("Jog step") == "10 mm / 10°", what="step mode")
            before = cl.pose("/robots/panda/links/8")
            page.get_by_role("button", name="+Z", exact=True).click(timeout=SLOW_MS)
            want = before[:3, 3] + [0.0, 0.0, 0.010]
            cl.wait_for(lambda: np.linalg.norm(cl.pose("/robots/panda/links/8")[:3, 3] - want) < 1e-4,
                        timeout=20, what="the flange 10 mm higher")
            # Undo from the page (the engine in its own process): back within 0.1 mm
            undo = page.get_by_role("button", name="Undo", exact=True)
            undo.wait_for(state="visible")
            page.wait_for_function("b => !b.disabled", arg=undo.element_handle(), timeout=10_000)
            undo.click(timeout=SLOW_MS)
            cl.wait_for(lambda: np.linalg.norm(cl.pose("/robots/panda/links/8")[:3, 3] - before[:3, 3]) < 1e-4,
                        timeout=20, what="the flange back where it was")
    finally:
        page.close()
