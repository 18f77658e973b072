"""Live reload and source selection: a file that cannot be shown leaves the shown robot running and the error visible."""

from __future__ import annotations

import shutil

import viser

from cinegen_app.scene.app import App, Source
from scene_sessions import FOURBAR, UNCLOSABLE


def test_reload_of_a_file_whose_loop_cannot_close_keeps_the_old_robot(tmp_path):
    """Truth: docs/app.md: live reload shows the error (here the loop and its residual in mm,
    from Kinematics.home) and keeps the old robot running; the watcher thread survives."""
    f = tmp_path / "fourbar.raff"
    shutil.copy(FOURBAR, f)
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    app = App(server, [Source("fourbar.raff", f)], rate=200, watch=False)
    try:
        old = app.robots[0]
        f.write_text(f.read_text().replace(*UNCLOSABLE))
        assert app.reload() is False
        assert app.robots == [old] and old.engine.running
        assert app.panels.controls.error.visible and "loop 3-5" in app.panels.controls.error.content and "mm" in app.panels.controls.error.content
        # the picker path (select) as well
        bad = Source("bad.raff", f)
        app.select(bad)
        assert app.robots == [old] and old.engine.running and app.current.label == "fourbar.raff"
        shutil.copy(FOURBAR, f)
        assert app.reload() is True and app.robots[0] is not old and app.robots[0].engine.running
    finally:
        app.close()
        server.stop()


def test_live_reload_keeps_the_old_robot_on_error(tmp_path):
    """Truth: docs/app.md: a broken file on disk shows the error (file:line:col) and keeps the
    robot; a fixed file rebuilds it."""
    f = tmp_path / "fourbar.raff"
    shutil.copy(FOURBAR, f)
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    app = App(server, [Source("fourbar.raff", f)], rate=200, watch=False)
    try:
        old = app.robots[0]
        f.write_text(f.read_text().replace("robot fourbar {", "robot fourbar {\n  link 99 { pred }"))
        assert app.reload() is False
        assert app.robots[0] is old and old.engine.running
        assert app.panels.controls.error.visible and f"{f.name}:" in app.panels.controls.error.content
        import re
        assert re.search(r":\d+:\d+:", app.panels.controls.error.content)
        shutil.copy(FOURBAR, f)
        assert app.reload() is True
        assert app.robots[0] is not old and not old.engine.running and app.robots[0].engine.running
        assert not app.panels.controls.error.visible
    finally:
        app.close()
        server.stop()
