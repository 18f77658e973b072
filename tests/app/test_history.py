"""Undo / Redo (scene/history.py) on the served MiniDelta: a real client's drag undone and redone,
a slider dragged through many values is one step, Reset is a step, 50 steps are kept.

Truths: the forward kinematics of the engine's q (the platform's pose), the robot's closed loops."""

from __future__ import annotations

import math

import numpy as np

from cinegen_app.client import Client
from cinegen_app.scene.history import MAX_STEPS, MERGE_S
from scene_sessions import delta, delta_app, wait_until  # noqa: F401 (fixtures)


def _platform(v):
    return v.kin.forward(v.engine.q)[30]


def _converged(v):
    wait_until(lambda: getattr(v.engine.last_result, "status", None) == "converged", what="converged")
    return _platform(v)


def test_undo_after_a_drag_restores_the_pose_and_redo_repeats_it(delta):
    app, v = delta
    app.history.clear()
    url = f"http://127.0.0.1:{app.server.get_port()}"
    with Client.connect(url) as cl:
        cl.wait_for_scene()
        name = "/robots/minidelta/gizmos/30"
        cl.wait_for(lambda: "30" in cl.gizmos("minidelta"), what="gizmo")
        before = _converged(v)
        start = cl.pose(name)
        path = [start.copy() for _ in range(4)]
        for k, T in enumerate(path):
            T[:3, 3] = start[:3, 3] + (k + 1) / 4 * np.array([0.012, -0.008, 0.01])
        cl.drag(name, path)
        wait_until(lambda: len(app.history.undo_stack) == 1, what="the drag is one step")
        moved = path[-1][:3, 3] - start[:3, 3]
        # the whole drag taken (its last update and its end), then undone
        wait_until(lambda: np.linalg.norm(_platform(v)[:3, 3] - before[:3, 3] - moved) < 1e-4,
                   what="platform at the drag's end")
        wait_until(lambda: not v.constraints.by_node[30].gizmo_sensor.dragging, what="the drag's end")
        after = _converged(v)
        assert app.history.undo()
        wait_until(lambda: np.linalg.norm(_platform(v)[:3, 3] - before[:3, 3]) < 1e-4, what="undone")
        assert np.linalg.norm(_converged(v)[:3, 3] - before[:3, 3]) < 1e-4  # within 0.1 mm
        assert app.history.redo()
        wait_until(lambda: np.linalg.norm(_platform(v)[:3, 3] - after[:3, 3]) < 1e-4, what="redone")
        P = v.kin.forward(v.engine.q)  # the loops are closed
        assert np.linalg.norm(P[15][:3, 3] - P[32][:3, 3]) < 1e-5
        assert not app.history.redo()  # nothing more to redo


def test_a_slider_drag_is_one_step_and_reset_is_another(delta):
    app, v = delta
    app.history.clear()
    url = f"http://127.0.0.1:{app.server.get_port()}"
    with Client.connect(url) as cl:
        cl.wait_for(lambda: "joint 1" in cl.gui_labels(), what="slider")
        q_home = v.engine.q
        for value in (5.0, 10.0, 15.0, 20.0):  # one drag of the slider: many updates
            cl.set_value("joint 1", value)
        wait_until(lambda: abs(math.degrees(v.engine.q[0]) - 20.0) < 1e-3, what="joint 1 at 20 deg")
        _converged(v)
        assert len(app.history.undo_stack) == 1
        q20 = v.engine.q
        cl.press("Reset to home")
        wait_until(lambda: len(app.history.undo_stack) == 2, what="Reset is a step")
        wait_until(lambda: np.allclose(v.engine.q, q_home, atol=1e-9), what="home")
        assert app.history.undo()  # back to 20 deg
        wait_until(lambda: np.allclose(v.engine.q, q20, atol=1e-6), what="the slider's end pose")
        assert app.history.undo()  # back home (the slider's start)
        wait_until(lambda: np.allclose(v.engine.q, q_home, atol=1e-6), what="the slider's start pose")
        assert not app.history.undo()
    v.engine.release_lock(None)
    v.engine.set_passive(None, False)


def test_fifty_steps_are_kept_and_merging_needs_the_same_slider(delta):
    app, v = delta
    h = app.history
    h.clear()
    for k in range(MAX_STEPS + 7):
        h.checkpoint("jog", [v], now=float(k))
    assert len(h.undo_stack) == MAX_STEPS
    h.clear()
    assert h.checkpoint("slider", [v], key=("minidelta", 1), now=0.0)
    assert not h.checkpoint("slider", [v], key=("minidelta", 1), now=0.5 * MERGE_S)
    assert h.checkpoint("slider", [v], key=("minidelta", 11), now=0.6 * MERGE_S)
    assert h.checkpoint("slider", [v], key=("minidelta", 11), now=2.0 * MERGE_S)
    assert len(h.undo_stack) == 3
