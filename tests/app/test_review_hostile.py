"""Hostile clients and files against the running app (in-process viser server, the four-bar).

Truths: the issues' contracts — a malformed message or a bad file never crashes a thread nor
puts absurd values into q; on reload errors the old robot is kept and the error shown; the GUI
shows mm and degrees; a removed constraint is gone (no ghost target) — and the GUI's own
declared ranges (slider min / max, dropdown options) as the bounds a client may set."""

from __future__ import annotations

import math
import shutil
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import viser

from cinegen_app import load_raff
from cinegen_app.client import Client
from cinegen_app.scene import meshes as M
from cinegen_app.scene.app import App, Source

REPO = Path(__file__).resolve().parents[2]
FOURBAR = REPO / "robots" / "fourbar.raff"
#: The four-bar with a 500 mm rocker: ground 200, crank 60, coupler 180 cannot reach it.
UNCLOSABLE = ("parameters { d 150 }", "parameters { d 500 }")


from polling import wait_until  # noqa: E402


@pytest.fixture(scope="module")
def fb():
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


def test_slider_value_beyond_its_range_is_clamped_to_the_range(fb):
    """Truth: the slider's own range (±180 deg for an unlimited revolute joint): a client sending
    1e300 deg must not lock joint 2 at 1.7e298 rad (where q + dq == q: the joint would be stuck)."""
    app, v, cl = fb
    try:
        s = v.sliders[2]
        cl.set_value("joint 2", 1e300)
        wait_until(lambda: 2 in v.engine.locks, what="lock on joint 2")
        lock = v.engine.locks[2]
        assert math.radians(s.min) - 1e-12 <= lock <= math.radians(s.max) + 1e-12
        i2 = v.joints.index(2)
        wait_until(lambda: abs(v.engine.q[i2]) <= math.pi + 1e-9, what="joint 2 within the slider range")
    finally:
        v.engine.release_lock(None)
        v.engine.set_passive(None, False)
        v.engine.reset()


def test_a_nan_slider_value_is_replaced_by_the_joint_value(fb):
    """Truth: the joint table / engine q: a NaN sent by one client is ignored by the engine and
    the slider (shared by every client) shows the joint's value again within a GUI period."""
    app, v, cl = fb
    i4 = v.joints.index(4)

    def at_rest():
        q = v.engine.q
        time.sleep(0.05)
        return np.array_equal(q, v.engine.q)
    wait_until(at_rest, what="four-bar at rest")
    q_before = v.engine.q
    cl.set_value("joint 4", float("nan"))
    barrier(app, cl)
    assert np.array_equal(v.engine.q, q_before)
    want = math.degrees(v.engine.q[i4])
    wait_until(lambda: math.isfinite(v.sliders[4].value) and abs(v.sliders[4].value - want) < 1e-2,
               timeout=3.0, what="slider shows the joint value again")


def test_dropdown_value_not_in_the_options_is_reverted(fb):
    """Truth: the dropdown's options: a value outside them changes nothing and the shared
    dropdown shows the real choice again (constraint dropdown and robot picker)."""
    app, v, cl = fb
    c = v.constraints[6]
    before = c.choice
    cl.set_value("constraint 6", "sensor 99 (laser)")
    cl.set_value("Robot", "no-such-file.raff")
    barrier(app, cl)
    assert c.choice == before
    wait_until(lambda: c.gui[0].value == before, timeout=3.0, what="constraint dropdown reverted")
    wait_until(lambda: app.panels.controls.picker.value == "fourbar.raff", timeout=3.0, what="robot picker reverted")
    assert app.robots[0] is v


def test_late_gizmo_update_after_remove_does_not_reattach(fb):
    """Truth: the issue (constraints are "added or removed dynamically"): once removed, a drag
    update still in flight from the browser must not put the node's target back in the engine."""
    app, v, cl = fb
    v.add_constraint(4, (), runtime=True)
    name = "/robots/fourbar/gizmos/4"
    cl.wait_for(lambda: "4" in cl.gizmos("fourbar"), what="gizmo 4")
    pose = cl.pose(name)
    cl.drag_start(name)
    barrier(app, cl)
    v.remove_constraint(4)
    assert 4 not in v.engine.attachments()
    pose[:3, 3] += [0.01, 0.0, 0.0]
    cl.drag_update(name, pose)
    cl.drag_end(name)
    barrier(app, cl)
    assert 4 not in v.constraints
    assert 4 not in v.engine.attachments()


def test_gui_shows_target_and_loop_errors_in_mm_and_degrees(fb):
    """Truth: the units rule (GUI: mm and degrees): an error of 1 mm and 0.1 rad reads 1.000 mm
    and 5.73 deg, not "100.000 mm" (the solver's max of metres and radians)."""
    app, v, cl = fb
    v.engine.stop()
    try:
        res = v.engine.last_result
        fake = replace(res, target_error=0.1, target_error_m=0.001, target_error_rad=0.1,
                       loop_error=0.002, loop_error_m=0.0005, loop_error_rad=0.002)
        with v.engine._lock:
            v.engine._last_result = fake
        app.update_gui()
        text = app.panels.status.status_md.content
        assert "100.000 mm" not in text and "2.000 mm" not in text, text
        assert "target error 1.000 mm" in text and "5.730 deg" in text, text
        assert "loop error 0.500 mm" in text and "0.115 deg" in text, text
    finally:
        v.engine.start()


def test_reload_of_a_file_whose_loop_cannot_close_keeps_the_old_robot(tmp_path):
    """Truth: the issues: live reload shows the error (here the loop and its residual in mm,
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


def test_serve_a_file_whose_loop_cannot_close_prints_the_error_and_exits_2(tmp_path):
    """Truth: the CLI contract (a file with errors: message on stderr, exit status 2), and
    issue 3 (the error names the loop and the residual in mm): no traceback."""
    f = tmp_path / "open.raff"
    f.write_text(FOURBAR.read_text().replace(*UNCLOSABLE))
    r = subprocess.run([sys.executable, "-m", "cinegen_app.cli", "serve", str(f), "--port", "0"],
                       cwd=REPO, capture_output=True, text=True, timeout=60)
    assert r.returncode == 2, r.stderr
    assert "loop 3-5" in r.stderr and " mm" in r.stderr, r.stderr
    assert "Traceback" not in r.stderr, r.stderr


def test_a_mesh_file_with_non_finite_vertices_is_refused(tmp_path):
    """Truth: "no NaN ever": a graphics file with a NaN or inf vertex would make the scene's
    bounds, the grid and the initial camera NaN; load_mesh must refuse it (the scene then
    draws generated geometry and notes the file)."""
    for bad in ("nan", "inf"):
        f = tmp_path / f"{bad}.nff"
        f.write_text(f"nff\nversion 2.0\nobj\n3\n0 0 0\n1 0 0\n0 1 {bad}\n1\n3 0 1 2\n")
        with pytest.raises(ValueError):
            M.load_mesh(f)
    ok = tmp_path / "ok.nff"
    ok.write_text("nff\nversion 2.0\nobj\n3\n0 0 0\n1 0 0\n0 1 0\n1\n3 0 1 2\n")
    assert np.isfinite(M.load_mesh(ok).vertices).all()


def test_device_gain_and_frame_from_a_client_stay_within_the_gui_options(fb):
    """Truth: the Devices panel's declared ranges (translation gain 0-1000 mm/s, rotation gain
    0-360 deg/s at full deflection; frame one of world / link / camera): a client sending 1e300
    or an unknown frame cannot push the device mapping beyond them."""
    from types import SimpleNamespace
    app, v, cl = fb
    g = app.server.gui
    mp = SimpleNamespace(translation_gain=1e-4, rotation_gain=1e-3, full_scale=(350.0, 350.0), frame="world")
    sen = SimpleNamespace(mapping=mp, set_camera=lambda R: None)
    fr = g.add_dropdown("review frame", ["world", "link", "camera"], initial_value="world")
    tg = g.add_slider("review translation gain", min=0.0, max=1000.0, step=5.0, initial_value=35.0)
    rg = g.add_slider("review rotation gain", min=0.0, max=360.0, step=1.0, initial_value=20.0)
    try:
        app.panels.devices.callbacks(sen, fr, tg, rg)
        cl.wait_for(lambda: "review rotation gain" in cl.gui_labels(), what="device GUI")
        cl.set_value("review translation gain", 1e300)
        cl.set_value("review rotation gain", 1e300)
        cl.set_value("review frame", "sideways")
        barrier(app, cl)
        assert mp.translation_gain * mp.full_scale[0] <= 1.0 + 1e-12  # m/s at full deflection
        assert mp.rotation_gain * mp.full_scale[1] <= math.radians(360.0) + 1e-12
        assert mp.frame == "world"
        wait_until(lambda: fr.value == "world", timeout=3.0, what="frame dropdown reverted")
    finally:
        for h in (fr, tg, rg):
            h.remove()


def test_a_constraint_removed_during_the_warning_update_leaves_the_link_its_colour(fb):
    """Truth: the issue (the warning colour shows a constraint that cannot be met; no
    constraint, no warning): the GUI thread colouring an unreachable target while another
    thread removes that constraint must not leave the link in the warning colour for good.
    The interleaving is forced: the removal happens inside the GUI thread's target read."""
    app, v, cl = fb
    v.engine.stop()
    try:
        c = v.add_constraint(4, (), runtime=True)
        far = v.engine.poses()[4].copy()
        far[:3, 3] += [0.2, 0.0, 0.0]
        v.engine.set_target(4, far)
        c.warn_since = time.monotonic() - 10.0
        real_target = v.engine.target

        def target_then_removed(node):
            out = real_target(node)
            if node == 4 and 4 in v.constraints:
                v.remove_constraint(4)  # "remove 4" pressed in between (its own thread)
            return out
        v.engine.target = target_then_removed
        try:
            v.update_warnings(time.monotonic())
        finally:
            del v.engine.target
        mesh, own = v.view.body_meshes[4]
        assert 4 not in v.constraints and 4 not in v.engine.attachments()
        assert tuple(mesh.color) == tuple(own), (mesh.color, own)
    finally:
        v.engine.reset()
        v.engine.start()
