"""A four-bar served in-process with one connected client (tests/app: GUI panels and constraints)."""

from __future__ import annotations

from pathlib import Path

import pytest
import viser

from cinegen_app import load_raff
from cinegen_app.client import Client
from cinegen_app.scene.app import App, Source
from polling import wait_until

REPO = Path(__file__).resolve().parents[1]
FOURBAR = REPO / "robots" / "fourbar.raff"
#: The four-bar with a 500 mm rocker: ground 200, crank 60, coupler 180 cannot reach it.
UNCLOSABLE = ("parameters { d 150 }", "parameters { d 500 }")


@pytest.fixture(scope="module")
def fb():
    """(app, its four-bar LiveRobot, a connected Client)."""
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    app = App(server, [Source("fourbar.raff", FOURBAR, load_raff(FOURBAR))], rate=200, watch=False)
    url = f"http://127.0.0.1:{server.get_port()}"
    try:
        with Client.connect(url) as cl:
            cl.wait_for_scene()
            cl.wait_for(lambda: "joint 2" in cl.gui_labels() and "constraint 6" in cl.gui_labels(), what="GUI")
            yield app, app.robots[0], cl
    finally:
        app.close()
        server.stop()


def barrier(app, cl):
    """Messages of one client are handled in order: toggle a checkbox and wait for it."""
    want = not app.show_frames
    cl.set_value("Show frames", want)
    wait_until(lambda: app.show_frames == want, what="barrier")
