"""A real browser (Debian Chromium through Playwright, software WebGL) against `cinegen serve panda-urdf`:
the Panda is drawn with its own meshes. Saves docs/screenshot-panda-urdf.png.

Truths: pixels. The pixels that change when "Show meshes" is switched off are the robot's; with
its meshes they are the Panda's white and grey (low colour saturation), with CINEGEN's generated
geometry instead they are the saturated palette colours.

Regenerate the picture: `pytest tests/e2e/test_urdf_browser.py` (it is rewritten on every run).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import browser_helpers as B

from cinegen_app.client import Client

pytestmark = [pytest.mark.browser, pytest.mark.e2e]

REPO = Path(__file__).resolve().parents[2]
SHOT = REPO / "docs" / "screenshot-panda-urdf.png"
W, H = 1200, 800
PANEL = 360  # px: viser's control panel on the right


@pytest.fixture(scope="module")
def browser():
    yield from B.browser_session()


def _settle(page, seconds: float = 1.0):
    # the 3D view left of viser's control panel (its text changes at the GUI rate)
    return B.stable_screenshot(page, at_least=seconds, region=slice(0, W - PANEL))


def test_panda_urdf_renders_with_its_meshes(browser, panda_urdf):
    _, srv = panda_urdf
    page = browser.new_page(viewport={"width": W, "height": H})
    try:
        B.open_app(page, srv.url)
        with Client.connect(srv.url) as c:
            c.wait_for_scene()
            meshes = _settle(page, 2.0)
            c.set_value("Show meshes", False)
            generated = _settle(page)
            c.set_value("Show meshes", True)
            again = _settle(page)
            # the documentation's picture: the meshes alone (the tool frame and the fingers' joint
            # nodes have no <visual>, so they would show generated geometry)
            c.set_value("Show generated geometry", False)
            _settle(page)
            page.screenshot(path=str(SHOT))
    finally:
        page.close()
    # the 3D view left of viser's control panel (its text changes at the GUI rate)
    meshes, generated, again = (img[:, : W - PANEL] for img in (meshes, generated, again))
    robot = np.abs(meshes - generated).max(axis=2) > 40  # the robot's pixels (meshes or generated)
    assert robot.mean() > 0.01, f"only {robot.mean():.4f} of the page changed with the meshes"

    def saturation(img):
        return (img.max(axis=2) - img.min(axis=2))[robot]
    grey_with_meshes = (saturation(meshes) < 40).mean()
    grey_generated = (saturation(generated) < 40).mean()
    assert grey_with_meshes > 0.8, f"with meshes only {grey_with_meshes:.2f} of the robot is white/grey"
    assert grey_generated < 0.5, f"the generated geometry is {grey_generated:.2f} grey: not the palette"
    # not all background either: the meshes are shaded (some darker than the page background)
    bg = np.median(meshes[:20, :20].reshape(-1, 3), axis=0)
    assert (np.abs(meshes[robot] - bg).max(axis=1) > 25).mean() > 0.5
    # showing the meshes again gives the first picture back
    assert (np.abs(again - meshes).max(axis=2) > 40)[robot].mean() < 0.2
