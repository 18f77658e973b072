"""Jogging (scene/jog.py) on the served Panda and MiniDelta: exact steps in world and tool frames,
hold-to-move along the tool's own axis at the jog speed, the stop after the release, joint steps.

Truths: the forward kinematics of the engine's q (`Kinematics.forward`, independent of the jog
code), the rigid-body geometry of a rotation, the closed loops of the MiniDelta (cut frames)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import viser

from cinegen_app import load_raff
from cinegen_app.rotations import matrix_to_rotvec
from cinegen_app.scene import jog as J
from cinegen_app.scene.app import App, Source
from scene_sessions import MINIDELTA, REPO, wait_until

PANDA = REPO / "robots" / "panda.raff"


def _app(path):
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    app = App(server, [Source(path.name, path, load_raff(path))], rate=500, watch=False)
    return server, app


@pytest.fixture(scope="module", params=["panda", "minidelta"])
def robot_app(request):
    server, app = _app(PANDA if request.param == "panda" else MINIDELTA)
    try:
        yield request.param, app
    finally:
        app.close()
        server.stop()


def _node_pose(r, node):
    """The node's pose from the forward kinematics of the engine's q (not from the engine's cache)."""
    return r.kin.forward(r.engine.q)[node]


def _settled(r, node, goal=None):
    """Wait until the engine has converged (and the node is at `goal`'s position when given)."""
    def ok():
        res = r.engine.last_result
        if getattr(res, "status", None) != "converged":
            return False
        if goal is not None:
            return np.linalg.norm(_node_pose(r, node)[:3, 3] - goal) < 2e-5
        return True
    wait_until(ok, what="the engine converged")
    return _node_pose(r, node)


def _fresh(app):
    r = app.robots[0]
    app.jogger.end()
    r.engine.reset()
    node = sorted(r.constraints)[0]
    r.set_choice(node, "gizmo")
    r.constraints.dragged = node
    return r, node


@pytest.mark.parametrize("frame", ["world", "tool"])
def test_ten_mm_step_moves_exactly_ten_mm(robot_app, frame):
    """A click in `10 mm / 10°` moves the link 10 mm (±0.05 mm) along the axis of the frame."""
    name, app = robot_app
    r, node = _fresh(app)
    jg = app.jogger
    jg.frame, jg.step_label = frame, "10 mm / 10°"
    for axis, k in (("X", 0), ("Z", 2), ("Y", 1)):
        for sign in (+1, -1):
            T0 = _settled(r, node)
            assert jg.step(axis, sign)
            e = np.eye(3)[k] * sign * 0.010
            want = T0[:3, 3] + (T0[:3, :3] @ e if frame == "tool" else e)
            T1 = _settled(r, node, goal=want)
            np.testing.assert_allclose(np.linalg.norm(T1[:3, 3] - T0[:3, 3]), 0.010, atol=5e-5)
            assert np.linalg.norm(T1[:3, 3] - want) < 5e-5
            if name == "panda":  # a full pose target: the orientation is kept
                assert np.linalg.norm(matrix_to_rotvec(T0[:3, :3].T @ T1[:3, :3])) < 1e-4
            else:  # the loops stay closed
                P = r.kin.forward(r.engine.q)
                assert np.linalg.norm(P[15][:3, 3] - P[32][:3, 3]) < 1e-5
                assert np.linalg.norm(P[25][:3, 3] - P[33][:3, 3]) < 1e-5


@pytest.mark.parametrize("robot_app", ["panda"], indirect=True)  # the MiniDelta's platform only translates
def test_ten_degree_step_turns_about_the_tool_axis(robot_app):
    """+Rz in tool frame turns the Panda's hand 10° about its own z, its origin kept."""
    name, app = robot_app
    r, node = _fresh(app)
    jg = app.jogger
    jg.frame, jg.step_label = "tool", "10 mm / 10°"
    T0 = _settled(r, node)
    jg.step("Rz", +1)
    wait_until(lambda: abs(np.linalg.norm(matrix_to_rotvec(T0[:3, :3].T @ _node_pose(r, node)[:3, :3]))
                           - math.radians(10)) < 1e-4, what="turned 10 degrees")
    T1 = _settled(r, node)
    rv = matrix_to_rotvec(T0[:3, :3].T @ T1[:3, :3])
    np.testing.assert_allclose(rv, [0.0, 0.0, math.radians(10.0)], atol=1e-4)
    assert np.linalg.norm(T1[:3, 3] - T0[:3, 3]) < 5e-5


def test_held_plus_z_in_tool_frame_moves_along_the_tool_axis_and_stops(robot_app):
    """Hold messages at HOLD_HZ for 0.5 s (a driven clock): the link moves along its own z at
    speed x LINEAR_SPEED_MAX, nothing sideways; the burst ends within 0.1 s of the last
    message and the link then stays where it is."""
    name, app = robot_app
    r, node = _fresh(app)
    jg = J.Jogger(lambda: app.robots)  # not the app's: its thread runs on the real clock
    jg.frame, jg.step_label, jg.speed = "tool", "continuous", 0.2
    T0 = _settled(r, node)
    z = T0[:3, 2]
    t, last_hold, held_until = 0.0, -1.0, 0.5
    jg.hold("Z", +1, now=t)
    assert jg.burst is not None
    last_update = t
    while t < held_until + 0.2:
        t = round(t + 1.0 / 60.0, 9)
        if t <= held_until and t - last_hold >= 1.0 / J.HOLD_HZ - 1e-9:
            jg.hold("Z", +1, now=t)
            last_hold = t
        active = jg.burst is not None
        jg.update(now=t)
        if jg.burst is None:
            break
        last_update = t
        if active:
            goal = jg.burst.target[:3, 3].copy()
            _settled(r, node, goal=goal)
    assert jg.burst is None
    last_message = max(x for x in (k / J.HOLD_HZ for k in range(100)) if x <= held_until)
    assert t - last_message <= 0.1  # stopped within 0.1 s of the release
    T1 = _settled(r, node)
    d = T1[:3, 3] - T0[:3, 3]
    along = float(d @ z)
    np.testing.assert_allclose(along, 0.2 * J.LINEAR_SPEED_MAX * last_update, rtol=0.01)
    assert np.linalg.norm(d - along * z) < 5e-5
    # released: the target was put onto the link; it holds there
    np.testing.assert_allclose(r.engine.target(node)[:3, 3], T1[:3, 3], atol=2e-5)


def test_joint_steps_move_one_joint_exactly(robot_app):
    """`J1 +` in `10 mm / 10°`: joint 1 is set 10° further (a serial joint set, every other joint
    kept), or its lock moved 10° (a loop's motor; the loops then follow with the joint held)."""
    name, app = robot_app
    r, node = _fresh(app)
    jg = app.jogger
    jg.step_label = "10 mm / 10°"
    _settled(r, node)
    q0 = r.engine.q
    seen = []
    r.engine.add_q_sink(seen.append)  # every q the engine stores, in order
    try:
        jg.joint_step(r, 0, +1)
        if name == "panda":
            hit = [q for q in seen if abs(q[0] - q0[0] - math.radians(10.0)) < 1e-12]
            assert hit, "joint 1 was never set 10 degrees further"
            np.testing.assert_allclose(hit[0][1:], q0[1:], atol=1e-9)
        else:
            jid = r.joints[0]
            np.testing.assert_allclose(r.engine.locks[jid] - q0[0], math.radians(10.0), atol=1e-12)
            wait_until(lambda: abs(r.engine.q[0] - q0[0] - math.radians(10)) < 1e-9, what="joint 1 moved")
            _settled(r, node)
            np.testing.assert_allclose(r.engine.q[0] - q0[0], math.radians(10.0), atol=1e-9)
    finally:
        r.engine.remove_q_sink(seen.append)
        r.engine.release_lock(None)
        r.engine.set_passive(None, False)


def test_nothing_to_jog_and_bad_frame():
    """No gizmo: nothing moves and False is returned; an unknown frame is a clear error."""
    jg = J.Jogger(lambda: [])
    assert jg.step("X", +1) is False
    assert jg.hold("X", +1, now=0.0) is False
    with pytest.raises(ValueError, match="jog frame"):
        J.moved(np.eye(4), "X", 0.01, "camera")


@pytest.mark.parametrize("robot_app", ["panda"], indirect=True)  # the MiniDelta's platform only translates
def test_world_frame_gizmo_is_drawn_unrotated_and_turns_the_link_about_world_z(robot_app):
    """Gizmo frame `world` (a real client): the Panda's gizmo is shown with the world's axes; a drag
    turning it 10° about world z turns the hand 10° about world z from its start orientation."""
    name, app = robot_app
    from cinegen_app.client import Client
    from cinegen_app.rotations import rotvec_to_matrix
    r, node = _fresh(app)
    gizmo = f"/robots/panda/gizmos/{node}"
    with Client.connect(f"http://127.0.0.1:{app.server.get_port()}") as cl:
        cl.wait_for_scene()
        cl.wait_for(lambda: "Gizmo frame" in cl.gui_labels() and cl.has_node(gizmo), what="Gizmo frame")
        T0 = _settled(r, node)
        assert np.linalg.norm(T0[:3, :3] - np.eye(3)) > 0.1  # the hand is not aligned with the world
        cl.set_value("Gizmo frame", "world")
        # the server's gizmo first: a drag's start orientation is the server's (the client's copy
        # may already read unrotated before the frame changed, and the drag then starts from it)
        wait_until(lambda: app.panels.drive.options.frame == "world", what="world frame")
        handle = r.constraints.by_node[node].handle
        wait_until(lambda: np.allclose(np.abs(np.asarray(handle.wxyz)), [1.0, 0.0, 0.0, 0.0], atol=1e-9),
                   what="the server's gizmo unrotated")
        cl.wait_for(lambda: np.allclose(cl.local_pose(gizmo)[:3, :3], np.eye(3), atol=1e-9), what="unrotated gizmo")
        start = cl.pose(gizmo)
        path = []
        for k in range(1, 4):
            T = start.copy()
            T[:3, :3] = rotvec_to_matrix([0.0, 0.0, np.radians(10.0) * k / 3]) @ start[:3, :3]
            path.append(T)
        cl.drag(gizmo, path)
        want = rotvec_to_matrix([0.0, 0.0, np.radians(10.0)]) @ T0[:3, :3]
        wait_until(lambda: np.linalg.norm(matrix_to_rotvec(want.T @ _node_pose(r, node)[:3, :3])) < 1e-4,
                   what="hand turned about world z")
        assert np.linalg.norm(_settled(r, node)[:3, 3] - T0[:3, 3]) < 5e-5
        cl.set_value("Gizmo frame", "link")
        wait_until(lambda: app.panels.drive.options.frame == "link", what="link frame again")


def test_a_burst_resumed_at_once_is_one_undo_step(robot_app):
    """Hold messages that stop for longer than HOLD_TIMEOUT_S end the burst; if they come back
    within RESUME_S it is the same step for Undo, later a new one (a driven clock)."""
    name, app = robot_app
    r, node = _fresh(app)
    jg = J.Jogger(lambda: app.robots)
    starts = []
    jg.on_start = starts.append
    jg.frame, jg.step_label = "world", "continuous"
    jg.hold("Z", +1, now=0.0)
    jg.update(now=J.HOLD_TIMEOUT_S + 0.01)
    assert jg.burst is None
    jg.hold("Z", +1, now=J.HOLD_TIMEOUT_S + 0.01 + 0.5 * J.RESUME_S)
    assert jg.burst is not None and len(starts) == 1
    jg.end(now=1.0)
    jg.hold("Z", +1, now=1.0 + 2 * J.RESUME_S)
    assert len(starts) == 2
    jg.end(now=2.0)
    jg.hold("X", +1, now=2.0 + 0.1)  # another button: another step
    assert len(starts) == 3
    jg.end()
