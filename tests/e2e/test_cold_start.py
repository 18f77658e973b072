"""A new machine: `cinegen serve` with an empty kernel cache draws the robot and answers a drag
while its kernels compile in the background (the solver runs them as plain Python meanwhile).

Truths: the link poses the server publishes to a headless client (they move towards the dragged
gizmo), the page's own preparation line, and the server's output (no "solver compiled" yet)."""

from __future__ import annotations

import os

import numpy as np
import pytest

from e2e_helpers import serving

from cinegen_app.client import Client
from cinegen_app.library import robots_dir
from cinegen_app.testing import ServerProcess

pytestmark = pytest.mark.e2e

ROOT = "/robots/minidelta"


@pytest.fixture
def cold_server(tmp_path):
    env = dict(os.environ, CINEGEN_CACHE_DIR=str(tmp_path / "kernels"))  # nothing compiled there
    yield from serving(ServerProcess([robots_dir() / "minidelta.raff"], env=env, compiled=False),
                       "cinegen serve minidelta.raff with an empty kernel cache")


def test_a_drag_is_answered_while_the_kernels_compile(cold_server):
    with Client.connect(cold_server.url) as c:
        c.wait_for_scene(30)
        gizmo = f"{ROOT}/gizmos/{c.gizmos('minidelta')[0]}"
        links = [f"{ROOT}/links/{n}" for n in c.links("minidelta")]
        c.wait_for(lambda: any("preparing solver…" in str(t) for t in c.gui_texts()), timeout=30,
                   what="the page's preparation line")
        before = c.poses(links)
        goal = c.pose(gizmo).copy()
        goal[:3, 3] += (0.01, -0.005, 0.0)  # 11 mm: within the MiniDelta's reach

        def moved():
            now = c.poses(links)
            return max(float(np.abs(now[k][:3, 3] - before[k][:3, 3]).max()) for k in links) > 1e-3

        c.drag_start(gizmo)
        c.drag_update(gizmo, goal)
        c.wait_for(moved, timeout=60, what="a link moved by the drag")
        c.drag_end(gizmo)
        assert not cold_server.compiled, "the kernels compiled before the drag: nothing was tested"
        assert cold_server.alive()
