"""Placement: several robots of one file side by side along y without overlapping."""

from __future__ import annotations

import viser

from cinegen_app.scene.app import App, Source
from scene_sessions import FOURBAR


def test_several_robots_side_by_side_do_not_overlap(tmp_path):
    """Truth: two copies of the four-bar in one file are placed apart along y: the y-extents of
    their node origins (plus the generated geometry radius) are disjoint."""
    text = FOURBAR.read_text()
    start = text.index("robot fourbar {")
    body = text[start:]
    two = text[:start] + body + "\n" + body.replace("robot fourbar {", "robot fourbar2 {")
    f = tmp_path / "two.raff"
    f.write_text(two)
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    app = App(server, [Source("two.raff", f)], rate=200, watch=False)
    try:
        assert [v.name for v in app.robots] == ["fourbar", "fourbar2"]
        spans = []
        for v in app.robots:
            ys = [T[1, 3] + v.offset[1] for T in v.engine.poses().values()]
            spans.append((min(ys) - v.view.radius, max(ys) + v.view.radius))
        (a0, a1), (b0, b1) = spans
        assert a1 < b0 or b1 < a0
        assert app.robots[0].prefix == "fourbar " and app.robots[1].prefix == "fourbar2 "
    finally:
        app.close()
        server.stop()
