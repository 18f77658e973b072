"""The Drive tab seen by a real websocket client on the MiniDelta: jog buttons (a click, held
buttons), Undo, snapping of a dragged gizmo, and the tabs in their order.

Truths: the forward kinematics of the engine's q, the world grid (the robot's placement offset),
the tab order of docs/app.md."""

from __future__ import annotations

import numpy as np

import polling
from cinegen_app.client import Client
from cinegen_app.scene.panels import gizmo_options as GO
from cinegen_app.scene.panels.tabs import TAB_ORDER
from cinegen_app.rotations import rotvec_to_matrix
from scene_sessions import delta, delta_app, wait_until  # noqa: F401 (fixtures)


def _platform(v):
    return v.kin.forward(v.engine.q)[30]


def _converged(v):
    wait_until(lambda: getattr(v.engine.last_result, "status", None) == "converged", what="converged")
    return _platform(v)


def _client(app):
    cl = Client.connect(f"http://127.0.0.1:{app.server.get_port()}")
    cl.wait_for(lambda: {"+Z", "Jog step", "Undo", "Snap (mm)"} <= set(cl.gui_labels()), what="Drive controls")
    cl.wait_for_scene()  # the controls may come before the scene's nodes
    return cl


def test_a_jog_click_moves_ten_mm_and_undo_brings_it_back(delta):
    app, v = delta
    with _client(app) as cl:
        cl.set_value("Jog step", "10 mm / 10°")
        cl.set_value("Jog frame", "world")
        wait_until(lambda: app.jogger.step_label == "10 mm / 10°" and app.jogger.frame == "world", what="settings")
        T0 = _converged(v)
        cl.press("+Z")
        want = T0[:3, 3] + [0.0, 0.0, 0.010]
        wait_until(lambda: np.linalg.norm(_platform(v)[:3, 3] - want) < 5e-5, what="10 mm up")
        wait_until(lambda: not cl.gui("Undo", kind="button").props.get("disabled"), what="Undo enabled")
        cl.press("Undo")
        wait_until(lambda: np.linalg.norm(_platform(v)[:3, 3] - T0[:3, 3]) < 1e-4, what="undone")
        cl.set_value("Jog step", "continuous")
        wait_until(lambda: app.jogger.step_label == "continuous", what="continuous")


def test_held_button_moves_and_the_robot_stops_when_the_messages_stop(delta):
    app, v = delta
    with _client(app) as cl:
        cl.set_value("Jog step", "continuous")
        cl.set_value("Jog frame", "world")
        wait_until(lambda: app.jogger.step_label == "continuous", what="continuous")
        T0 = _converged(v)
        uuid = cl.gui("−X", kind="button").uuid
        hold = {"type": "GuiButtonHoldMessage", "uuid": uuid, "frequency": 30.0}
        cl.send(hold)
        wait_until(lambda: app.jogger.burst is not None, what="a burst")
        # hold messages at their rate until the platform has moved (the button is held)
        moved = polling.wait_until(lambda: (cl.send(hold) or True) and _platform(v)[0, 3] < T0[0, 3] - 0.002,
                                   10.0, "moving along -x", interval=1.0 / 30.0)
        assert moved
        wait_until(lambda: app.jogger.burst is None, what="the burst ended without hold messages")
        T1 = _converged(v)
        assert T1[0, 3] < T0[0, 3] - 0.002
        assert abs(T1[1, 3] - T0[1, 3]) < 5e-5 and abs(T1[2, 3] - T0[2, 3]) < 5e-5
        np.testing.assert_allclose(v.engine.target(30)[:3, 3], T1[:3, 3], atol=2e-5)  # it holds


def test_snap_puts_a_dragged_target_on_the_world_grid(delta):
    app, v = delta
    with _client(app) as cl:
        cl.set_value("Snap (mm)", 5.0)
        cl.set_value("Gizmo frame", "world")
        opts = app.panels.drive.options
        wait_until(lambda: abs(opts.snap_m - 0.005) < 1e-12 and opts.frame == "world", what="snap set")
        name = "/robots/minidelta/gizmos/30"
        cl.wait_for(lambda: cl.has_node(name), what=f"the gizmo {name}")
        start = cl.pose(name)
        path = [start.copy() for _ in range(3)]
        for k, T in enumerate(path):
            T[:3, 3] = start[:3, 3] + (k + 1) / 3 * np.array([0.0071, -0.0032, 0.0113])
        cl.drag(name, path)
        goal_world = path[-1][:3, 3]  # (the client drags in world coordinates)
        seen = []  # the last target looked at: named when the wait fails

        def on_grid():
            w = v.engine.target(30)[:3, 3] + v.offset
            seen[:] = [w]
            return np.allclose(w, np.round(w / 0.005) * 0.005, atol=1e-9) and np.all(np.abs(w - goal_world) <= 0.0025 + 1e-9)
        try:
            wait_until(on_grid, what="target on the 5 mm grid, nearest to the drag")
        except AssertionError as exc:
            raise AssertionError(f"{exc}: target (world) {seen[0] if seen else None}, dragged to {goal_world}, "
                                 f"snap {opts.snap_m} m in the {opts.frame} frame") from None
        cl.set_value("Snap (mm)", 0.0)
        cl.set_value("Gizmo frame", "link")
        wait_until(lambda: opts.snap_m == 0.0 and opts.frame == "link", what="snap off")


def test_snap_pose_link_grid_and_angle():
    """In the link frame the displacement snaps along the link's start axes; a turn's angle snaps."""
    R0 = rotvec_to_matrix([0.0, 0.0, np.radians(30.0)])
    start = np.eye(4)
    start[:3, :3], start[:3, 3] = R0, [0.1, 0.2, 0.3]
    drag = start.copy()
    drag[:3, 3] += R0 @ np.array([0.0127, -0.0049, 0.0])
    drag[:3, :3] = rotvec_to_matrix([0.0, 0.0, np.radians(7.0)]) @ R0
    T = GO.snap_pose(drag, R0, start, "link", 0.005, np.radians(5.0))
    np.testing.assert_allclose(R0.T @ (T[:3, 3] - start[:3, 3]), [0.015, -0.005, 0.0], atol=1e-12)
    np.testing.assert_allclose(T[:3, :3], rotvec_to_matrix([0.0, 0.0, np.radians(35.0)]), atol=1e-12)
    # off: the pose as dragged
    np.testing.assert_allclose(GO.snap_pose(drag, R0, start, "link", 0.0, 0.0), drag, atol=1e-12)


def test_tabs_in_their_order_and_a_task_tab_in_its_place(delta):
    app, v = delta
    names = app.panels.tabs.names()
    assert names == [n for n in TAB_ORDER if n in names]
    assert {"Drive", "Safety", "Record", "Plots", "Info"} <= set(names) and "Robot link" not in names
    with app.panels.tabs.tab("Task"):
        md = app.server.gui.add_markdown("tasks here")
    names = app.panels.tabs.names()
    assert names.index("Task") == names.index("Drive") + 1 and names.index("Task") < names.index("Safety")
    md.remove()


def test_undo_and_redo_hotkeys(delta):
    """The Undo / Redo commands (Ctrl+Z, Ctrl+Shift+Z in the browser) act like the buttons."""
    app, v = delta
    app.history.clear()
    drive = app.panels.drive
    with _client(app) as cl:
        cl.set_value("Jog step", "1 mm / 1°")
        cl.set_value("Jog frame", "world")
        wait_until(lambda: app.jogger.step_label == "1 mm / 1°" and app.jogger.frame == "world", what="settings")
        T0 = _converged(v)
        cl.press("−Y")
        want = T0[:3, 3] + [0.0, -0.001, 0.0]
        wait_until(lambda: np.linalg.norm(_platform(v)[:3, 3] - want) < 5e-5, what="1 mm along -y")
        cl.send({"type": "CommandTriggerMessage", "uuid": drive.undo_command._impl.uuid})
        wait_until(lambda: np.linalg.norm(_platform(v)[:3, 3] - T0[:3, 3]) < 5e-5, what="undone by the hotkey")
        cl.send({"type": "CommandTriggerMessage", "uuid": drive.redo_command._impl.uuid})
        wait_until(lambda: np.linalg.norm(_platform(v)[:3, 3] - want) < 5e-5, what="redone by the hotkey")
        cl.set_value("Jog step", "continuous")
        wait_until(lambda: app.jogger.step_label == "continuous", what="continuous")


def test_translate_and_rotate_toggle_the_gizmo_parts(delta):
    """Each gizmo's folder "Gizmo <id>" holds "Translate" and "Rotate" (the MiniDelta's platform
    gizmo is position-only: no "Rotate"); Translate off hides the gizmo's arrows and planes.
    Truth: the transform-control handle's own flags, as viser sends them to the browser."""
    app, v = delta
    with _client(app) as cl:
        cl.wait_for(lambda: "Gizmo 30" in cl.gui_labels() and "Translate" in cl.gui_labels(), what="the gizmo's folder")
        assert "Rotate" not in cl.gui_labels()  # the platform gizmo: position only
        handle = v.constraints[30].handle
        assert not handle.disable_axes and not handle.disable_sliders
        cl.set_value("Translate", False)
        wait_until(lambda: handle.disable_axes and handle.disable_sliders, what="arrows hidden")
        cl.set_value("Translate", True)
        wait_until(lambda: not handle.disable_axes and not handle.disable_sliders, what="arrows back")
