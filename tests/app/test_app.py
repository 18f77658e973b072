"""The composed app seen by real websocket clients: node names, drag and GUI, the robot picker, a missing serial port, two clients at once.

Truths: docs/scene.md (node names, GUI labels), the engine's own state, rigid-body geometry."""

from __future__ import annotations

import time

import numpy as np
import viser

from cinegen_app.client import Client
from cinegen_app.scene.app import App, Source
from scene_sessions import FOURBAR, MINIDELTA, REPO, delta, delta_app, handle_pos, wait_until  # noqa: F401 (fixtures)


SERIAL_DOC = """RAFF Serial
sensor 1 { translation 3 rotation 0 device gizmo }
sensor 2 { port "/dev/cinegen-no-such-port" translation 3 rotation 3 device spaceball }
robot arm {
  link 1 { pred 0 parameters { theta 0 r 0 } type revolute }
  link 2 { pred 1 parameters { d 300 theta 90 r 0 } type revolute }
  frame 3 { pred 2 parameters { d 200 } }
  constraint { link 3 sensor ( 2 1 0 ) }
}
"""



def test_websocket_client_sees_names_drag_and_gui(delta):
    """Truth: the viser 1.1.1 wire format (docs/client.md): a real websocket client receives the documented
    node names and GUI labels; dragging the gizmo moves the platform it sees; a NaN pose is
    rejected (counted, state untouched)."""
    app, v = delta
    url = f"http://127.0.0.1:{app.server.get_port()}"
    with Client.connect(url) as cl:
        cl.wait_for_scene()  # the replay may deliver a node's newest pose after other nodes
        cl.wait_for(lambda: "minidelta" in cl.robots() and "30" in cl.gizmos("minidelta"), what="scene")
        assert "30" in cl.links("minidelta") and "1" in cl.links("minidelta")
        want = {"Robot", "Reset to home", "free", "Show frames", "Show meshes", "Show generated geometry",
                "joint 1", "joint 11", "joint 21", "constraint 30", "remove 30"}
        cl.wait_for(lambda: want <= set(cl.gui_labels()), what=f"GUI labels {want}")
        name = "/robots/minidelta/gizmos/30"
        # viser's replay skips a pose superseded while the replay runs and delivers the newer one
        # right after ReplayDone: wait until the client has the pose the server last published
        # (the fixture has just reset the robot, so it may still be moving home)
        wait_until(lambda: np.linalg.norm(v.engine.poses()[30][:3, 3] - v.engine.target(30)[:3, 3]) < 1e-9,
                   what="platform at rest at home")
        cl.wait_for(lambda: np.linalg.norm(cl.local_pose("/robots/minidelta/links/30")[:3, 3]
                                           - handle_pos(v.view.node_handles[30])) < 1e-6, what="client in sync")
        start = cl.pose("/robots/minidelta/links/30")
        goal = start.copy()
        goal[:3, 3] += [0.0, 0.015, 0.01]
        path = [start.copy() for _ in range(5)]
        for k, T in enumerate(path):
            T[:3, 3] = start[:3, 3] + (k + 1) / 5 * (goal[:3, 3] - start[:3, 3])
        cl.drag(name, path)
        cl.wait_for(lambda: np.linalg.norm(cl.pose("/robots/minidelta/links/30")[:3, 3] - goal[:3, 3]) < 2e-4,
                    what="platform follows the drag")
        # garbage: a NaN pose in a drag update
        before = app.rejected
        cl.send({"type": "TransformControlsDragStartMessage", "name": name, "owner": ""})
        time.sleep(0.2)  # the start phase pushes the gizmo's current pose: take it as reference
        tgt = v.engine.target(30)
        cl.send({"type": "TransformControlsUpdateMessage", "name": name, "wxyz": [1.0, 0.0, 0.0, 0.0],
                 "position": [float("nan"), 0.0, 0.0], "owner": ""})
        cl.send({"type": "TransformControlsUpdateMessage", "name": name, "wxyz": [0.0, 0.0, 0.0, 0.0],
                 "position": [0.0, 0.0, 0.0], "owner": ""})
        cl.send({"type": "TransformControlsDragEndMessage", "name": name, "owner": ""})
        wait_until(lambda: app.rejected >= before + 2, what="rejections counted")
        np.testing.assert_array_equal(v.engine.target(30), tgt)
        assert np.all(np.isfinite(v.engine.q))
        assert np.all(np.isfinite(handle_pos(v.constraints[30].handle)))


def test_picker_switches_robot_and_display_checkboxes(tmp_path):
    """Truth: docs/app.md: the dropdown shows one file at a time (scene and engine rebuilt); the
    display checkboxes hide and show frames / meshes / generated geometry."""
    srcs = [Source("fourbar.raff", FOURBAR), Source("minidelta.raff", MINIDELTA)]
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    app = App(server, srcs, rate=200, watch=False)
    try:
        first = app.robots[0]
        assert first.name == "fourbar"
        url = f"http://127.0.0.1:{server.get_port()}"
        with Client.connect(url) as cl:
            cl.wait_for_scene()  # the replay may deliver a node's newest pose after other nodes
            cl.wait_for(lambda: "fourbar" in cl.robots(), what="fourbar")
            cl.set_value("Robot", "minidelta.raff")
            cl.wait_for(lambda: cl.robots() == ["minidelta"], what="minidelta only", timeout=15)
            wait_until(lambda: app.robots and app.robots[0].name == "minidelta", what="view rebuilt")
            assert not first.engine.running
            v = app.robots[0]
            assert all(not ax.visible for ax in v.view.axes)  # frames hidden by default
            cl.set_value("Show frames", True)
            wait_until(lambda: all(ax.visible for ax in v.view.axes), what="frames shown")
            # link 1 has a graphics file (bras.nff): mesh shown, generated geometry hidden
            assert v.view.mesh_nodes[1] and all(m.visible for m in v.view.mesh_nodes[1])
            assert all(not g.visible for g in v.view.geom_nodes[1])
            cl.set_value("Show meshes", False)
            wait_until(lambda: all(g.visible for g in v.view.geom_nodes[1]), what="generated geometry replaces the mesh")
            assert all(not m.visible for m in v.view.mesh_nodes[1])
            cl.set_value("Show generated geometry", False)
            wait_until(lambda: all(not g.visible for g in v.view.geom_nodes[2]), what="generated geometry hidden")
    finally:
        app.close()
        server.stop()


def test_serial_sensor_on_a_missing_port_does_not_stop_the_app():
    """Truth: docs/app.md: a serial device that is absent leaves the app running; the constraint
    offers gizmo, the device and free; closing the app stops the device's reader thread."""
    import threading
    from cinegen_app import parse_raff
    doc = parse_raff(SERIAL_DOC)
    before = set(threading.enumerate())
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    app = App(server, [Source("serial", None, doc)], rate=200, watch=False)
    try:
        v = app.robots[0]
        c = v.constraints[3]
        assert c.options == ["gizmo", "sensor 2 (spaceball)", "free"]
        assert c.choice == "sensor 2 (spaceball)"  # the first sensor of the constraint
        sen = v.sensors.get(2)
        assert sen is not None and v.engine.attachments()[3][0] is sen
        assert sen.status != "ok"
        assert any(t.name == "serial-spaceball-2" and t.is_alive() for t in threading.enumerate())
        v.set_choice(3, "free")
        assert 3 not in v.engine.attachments()
    finally:
        app.close()
        server.stop()
    time.sleep(0.2)
    leftover = [t for t in set(threading.enumerate()) - before if t.is_alive() and ("cinegen" in t.name or t.name.startswith("serial-"))]
    assert not leftover, leftover


def test_two_clients_drag_two_links_at_once():
    """Truth: docs/scene.md: two browsers drag the two hands of the two-arm robot at the same time;
    each hand reaches its own (reachable, 2 cm) goal and both clients see both motions."""
    import threading
    path = REPO / "robots" / "twoarm.raff"
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    app = App(server, [Source("twoarm.raff", path)], rate=500, watch=False)
    try:
        v = app.robots[0]
        url = f"http://127.0.0.1:{server.get_port()}"
        with Client.connect(url) as a, Client.connect(url) as b:
            for cl in (a, b):
                cl.wait_for_scene()
                cl.wait_for(lambda cl=cl: {"17", "27"} <= set(cl.gizmos(v.name)), what="gizmos")
            goals = {}
            for node, cl, d in ((17, a, [0.0, 0.0, 0.02]), (27, b, [0.0, 0.0, -0.02])):
                start = cl.pose(f"/robots/{v.name}/links/{node}")
                goal = start.copy()
                goal[:3, 3] += d
                steps = []
                for k in range(10):
                    T = start.copy()
                    T[:3, 3] += (k + 1) / 10 * np.array(d)
                    steps.append(T)
                goals[node] = (cl, goal, steps)
            ts = [threading.Thread(target=cl.drag, args=(f"/robots/{v.name}/gizmos/{n}", steps, 0.01))
                  for n, (cl, goal, steps) in goals.items()]
            for t in ts:
                t.start()
            for t in ts:
                t.join()
            for cl in (a, b):
                for node, (_, goal, _) in goals.items():
                    cl.wait_for(lambda cl=cl, node=node, goal=goal: np.linalg.norm(
                        cl.pose(f"/robots/{v.name}/links/{node}")[:3, 3] - goal[:3, 3]) < 5e-4,
                        what=f"node {node} at its goal", timeout=15)
    finally:
        app.close()
        server.stop()
