"""The GUI panels against hostile clients: values outside a control's declared range or options
are clamped or reverted, and the status texts are in mm and degrees.

Truths: the GUI's own declared ranges (slider min / max, dropdown options) as the bounds a
client may set; the engine's q and locks; the units rule (GUI: mm and degrees)."""

from __future__ import annotations

import math
import time
from dataclasses import replace

import numpy as np

from cinegen_app.client import Client
from scene_sessions import barrier, delta, delta_app, fb, loop_gap, wait_until  # noqa: F401 (fixtures)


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


def test_device_gain_and_frame_from_a_client_stay_within_the_gui_options(fb):
    """Truth: the Devices panel's declared ranges (translation gain 0-1000 mm/s, rotation gain
    0-360 deg/s at full deflection; frame one of world / link / camera): a client sending 1e300
    or an unknown frame cannot push the device mapping beyond them."""
    from types import SimpleNamespace
    app, v, cl = fb
    g = app.server.gui
    mp = SimpleNamespace(translation_gain=1e-4, rotation_gain=1e-3, full_scale=(350.0, 350.0), frame="world")
    sen = SimpleNamespace(mapping=mp, set_camera=lambda R: None)
    fr = g.add_dropdown("test frame", ["world", "link", "camera"], initial_value="world")
    tg = g.add_slider("test translation gain", min=0.0, max=1000.0, step=5.0, initial_value=35.0)
    rg = g.add_slider("test rotation gain", min=0.0, max=360.0, step=1.0, initial_value=20.0)
    try:
        app.panels.devices.callbacks(sen, fr, tg, rg)
        cl.wait_for(lambda: "test rotation gain" in cl.gui_labels(), what="device GUI")
        cl.set_value("test translation gain", 1e300)
        cl.set_value("test rotation gain", 1e300)
        cl.set_value("test frame", "sideways")
        barrier(app, cl)
        assert mp.translation_gain * mp.full_scale[0] <= 1.0 + 1e-12  # m/s at full deflection
        assert mp.rotation_gain * mp.full_scale[1] <= math.radians(360.0) + 1e-12
        assert mp.frame == "world"
        wait_until(lambda: fr.value == "world", timeout=3.0, what="frame dropdown reverted")
    finally:
        for h in (fr, tg, rg):
            h.remove()


def test_motor_slider_locks_exactly_free_and_reset_buttons(delta):
    """Truth: an actuated joint's slider holds that joint at the slider value exactly (the
    solver removes it from the variables), loops stay closed; "free" releases every lock;
    "Reset to home" returns q to kin.home()."""
    app, v = delta
    url = f"http://127.0.0.1:{app.server.get_port()}"
    i1 = v.joints.index(1)
    with Client.connect(url) as cl:
        cl.wait_for_scene()  # the replay may deliver a node's newest pose after other nodes
        cl.wait_for(lambda: "joint 1" in cl.gui_labels(), what="sliders")
        cl.set_value("joint 1", 45.0)
        wait_until(lambda: v.engine.locks.get(1) is not None, what="lock")
        wait_until(lambda: abs(v.engine.q[i1] - np.radians(45.0)) < 1e-12, what="joint at the slider value")
        time.sleep(0.1)
        with app.build_lock:
            assert loop_gap(v) < 1e-5
        assert v.engine.q[i1] == v.engine.locks[1]
        cl.press("free")
        wait_until(lambda: not v.engine.locks, what="locks released")
        cl.press("Reset to home")
        wait_until(lambda: np.allclose(v.engine.q, v.engine.home, atol=1e-9), what="home")


def test_an_added_panel_is_built_rebuilt_and_refreshed(fb):
    """`Panels.add`: a new panel is built at once, rebuilt with the shown robots and refreshed
    by the GUI thread at its rate; a connected client sees its control."""
    from cinegen_app.scene.panels.core import Panel
    app, v, cl = fb

    class Counter(Panel):
        def build(self):
            self.builds, self.rebuilds, self.refreshes = 1, 0, 0
            self.button = self.gui.add_button("test panel button")

        def rebuild(self):
            self.rebuilds += 1

        def refresh(self, now):
            self.refreshes += 1
    p = app.panels.add(Counter(app))
    try:
        assert p.builds == 1 and p.rebuilds == 1
        wait_until(lambda: p.refreshes >= 2, timeout=5.0, what="refreshed by the GUI thread")
        cl.wait_for(lambda: "test panel button" in cl.gui_labels(), what="panel control")
    finally:
        app.panels.panels.remove(p)
        p.button.remove()
