"""Scene wiring in-process: a viser server on a free port, the MiniDelta, a real websocket client.

Truths: rigid-body geometry of the Delta (the loop-cut frames coincide, the platform stays level
and follows a reachable target), the documented scene node names and GUI labels (docs/scene.md),
the engine's own state for what the GUI buttons must do (locks, home)."""

from __future__ import annotations

import shutil
import time
from pathlib import Path

import numpy as np
import pytest

import polling
import viser

from cinegen_app import load_raff
from cinegen_app.client import Client
from cinegen_app.scene.app import App, Source

REPO = Path(__file__).resolve().parents[2]
MINIDELTA = REPO / "robots" / "minidelta.raff"
FOURBAR = REPO / "robots" / "fourbar.raff"


def wait_until(pred, timeout=15.0, what="condition"):
    return polling.wait_until(pred, timeout, what)


@pytest.fixture(scope="module")
def delta_app():
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    app = App(server, [Source("minidelta.raff", MINIDELTA, load_raff(MINIDELTA))], rate=500, watch=False)
    try:
        yield app
    finally:
        app.close()
        server.stop()


@pytest.fixture()
def delta(delta_app):
    v = delta_app.robots[0]
    v.engine.reset()
    for n in list(v.constraints):
        if v.constraints[n].runtime:
            v.remove_constraint(n)
    v.set_choice(30, "gizmo")
    yield delta_app, v


def handle_pos(h):
    return np.array(h.position, dtype=float)


def loop_gap(v):
    """Max distance between the cut frames 15/32 and 25/33 from the published link nodes (m)."""
    p = {n: handle_pos(v.view.node_handles[n]) for n in (15, 32, 25, 33)}
    return max(np.linalg.norm(p[15] - p[32]), np.linalg.norm(p[25] - p[33]))


def test_node_names_follow_the_documented_scheme(delta):
    """Truth: docs/scene.md: /robots/<robot>/base, /links/<id> for every link and frame,
    /gizmos/<id> for the sensor-constrained platform (node 30)."""
    app, v = delta
    rob = load_raff(MINIDELTA).robots["minidelta"]
    assert v.root == "/robots/minidelta"
    names = {v.node_name(n) for n in v.view.node_handles}
    assert "/robots/minidelta/base" in names
    for nid in list(rob.links) + list(rob.frames):
        assert f"/robots/minidelta/links/{nid}" in names
    assert v.constraints[30].handle.name == "/robots/minidelta/gizmos/30"
    # translation-only sensor (rotation 0): the rotation rings are hidden
    assert v.constraints[30].handle.disable_rotations is True


def test_gizmo_pose_moves_the_published_links_and_loops_stay_closed(delta):
    """Truth: a reachable 20 mm platform move: the published platform node reaches it within
    0.1 mm, the cut frames coincide (0.01 mm), the platform stays level (z axis = base z)."""
    app, v = delta
    c = v.constraints[30]
    p0 = handle_pos(v.view.node_handles[30])
    goal = p0 + np.array([0.02, -0.01, 0.015])
    assert c.gizmo_sensor.push_pose(goal, (1.0, 0.0, 0.0, 0.0))
    # (the publisher thread writes the handles one by one: wait for a consistent frame)
    wait_until(lambda: np.linalg.norm(handle_pos(v.view.node_handles[30]) - goal) < 1e-4 and loop_gap(v) < 1e-5,
               what="platform at goal, loops closed")
    time.sleep(0.1)
    with app.build_lock:  # the publisher holds it while it writes a frame
        assert loop_gap(v) < 1e-5
        assert np.linalg.norm(handle_pos(v.view.node_handles[30]) - goal) < 1e-4
    wxyz = np.array(v.view.node_handles[30].wxyz)
    from cinegen_app.sensors.gizmo import quat_wxyz_to_matrix
    np.testing.assert_allclose(quat_wxyz_to_matrix(wxyz)[:, 2], [0, 0, 1], atol=1e-6)
    # the motors moved (a Delta moves its platform with its three motors)
    q = v.engine.q
    assert np.max(np.abs(q[[v.joints.index(j) for j in (1, 11, 21)]] - v.engine.home[[v.joints.index(j) for j in (1, 11, 21)]])) > 1e-3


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


def test_click_attaches_a_gizmo_and_remove_detaches(delta):
    """Truth: docs/scene.md: clicking any link adds a runtime sensor constraint (gizmo at that link,
    listed in the GUI); "remove" takes it away again."""
    app, v = delta
    url = f"http://127.0.0.1:{app.server.get_port()}"
    with Client.connect(url) as cl:
        cl.wait_for_scene()  # the replay may deliver a node's newest pose after other nodes
        cl.wait_for(lambda: "minidelta" in cl.robots(), what="scene")
        cl.click("/robots/minidelta/links/2/geom/joint")
        cl.wait_for(lambda: "2" in cl.gizmos("minidelta"), what="gizmo on link 2")
        assert 2 in v.engine.attachments()
        cl.wait_for(lambda: "constraint 2" in cl.gui_labels(), what="constraint listed")
        cl.set_value("constraint 2", "free")
        wait_until(lambda: 2 not in v.engine.attachments(), what="link 2 free")
        cl.press("remove 2")
        cl.wait_for(lambda: "2" not in cl.gizmos("minidelta"), what="gizmo removed")
        assert 2 not in v.constraints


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


PLANAR_2R = """RAFF Planar
sensor 1 { translation 3 rotation 0 device gizmo }
robot arm {
  link 1 { pred 0 parameters { theta 0 r 0 } type revolute }
  link 2 { pred 1 parameters { d 300 theta 90 r 0 } type revolute }
  frame 3 { pred 2 parameters { d 200 } }
  constraint { link 3 sensor ( 1 0 ) }
}
"""


def test_singularity_panel_turns_red_when_the_arm_stretches():
    """Truth: the planar 2R arm's position Jacobian (closed form): at theta2 = 90 deg its in-plane
    singular values are l1*l2/... > 0 (rank 2, the z row is structurally zero); stretched
    (theta2 = 0) the smallest in-plane one is 0 -> the bar goes to 0 and red."""
    from cinegen_app import parse_raff
    doc = parse_raff(PLANAR_2R)
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    app = App(server, [Source("planar", None, doc)], rate=200, watch=False)
    try:
        v = app.robots[0]
        smin, manip, node = v.singularity()
        assert node == 3
        # closed form at theta2 = 90 deg: J_xy = [[-l2, -l2], [l1, 0]] (l1 = 0.3, l2 = 0.2)
        ref = np.linalg.svd(np.array([[-0.2, -0.2], [0.3, 0.0]]), compute_uv=False)
        assert smin == pytest.approx(ref.min(), rel=1e-6)
        assert manip == pytest.approx(np.prod(ref), rel=1e-6)
        app.update_gui()
        assert app.panels.singularity.bar.color == "green" and app.panels.singularity.bar.value == pytest.approx(100.0)
        v.engine.set_joint(2, 0.0)
        smin, manip, _ = v.singularity()
        assert smin < 1e-9
        app.update_gui()
        assert app.panels.singularity.bar.color == "red" and app.panels.singularity.bar.value < 1e-6
    finally:
        app.close()
        server.stop()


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


def _world_points_at_home(v):
    """Every drawn vertex at home in the world, from the RAFF file independently of the scene:
    graphics files loaded again with trimesh, generated geometry of nodes without a file, all
    placed by kin.forward(home) and the robot's placement frame."""
    from cinegen_app import Kinematics
    from cinegen_app.scene import meshes as M
    kin = Kinematics(v.robot)
    poses = kin.forward(np.asarray(kin.home(), dtype=float))
    pts = []
    for nid in [0] + list(v.robot.links) + list(v.robot.frames):
        node = v.robot.node(nid)
        T = np.asarray(poses.get(nid, np.eye(4)))
        files = list(getattr(node, "filenames", []) or [])
        if files:
            for fn in files:
                m = M.load_mesh(fn, getattr(node, "mesh_scale", 0.001))
                pts.append(m.vertices @ T[:3, :3].T + T[:3, 3])
        else:
            g = M.generated_geometry(v.robot, nid, v.view.radius)
            for part in ("joint", "body", "rail"):
                if g[part] is not None:
                    pts.append(g[part].vertices @ T[:3, :3].T + T[:3, 3])
    return np.vstack(pts) + np.asarray(v.view.root_handle.position)


def test_the_delta_stands_on_the_grid_and_link_poses_stay_in_the_base_frame(delta):
    """Truth: the MiniDelta hangs below its base (platform at z = -200 mm at home, RAFF file
    comment): its placement frame lifts it so that its lowest vertex is on the grid (z = 0,
    within 0.1 mm), the placement is a pure translation, and the link nodes keep their
    base-frame poses (kin.forward at home)."""
    app, v = delta
    pts = _world_points_at_home(v)
    assert abs(pts[:, 2].min()) < 1e-4
    root = np.asarray(v.view.root_handle.position)
    assert root[2] > 0.2  # at least the 200 mm of the platform below the base
    np.testing.assert_allclose(v.view.root_handle.wxyz, [1, 0, 0, 0])
    wait_until(lambda: np.allclose(handle_pos(v.view.node_handles[30]), v.engine.poses()[30][:3, 3], atol=1e-9),
               what="platform published")
    np.testing.assert_allclose(handle_pos(v.view.node_handles[30]), [0.0, 0.0, -0.2], atol=1e-6)


def test_a_world_drag_of_the_lifted_delta_gives_the_base_frame_target(delta):
    """Truth: frame composition: a gizmo dragged to a WORLD position p_w (the browser's view)
    sets the target p_w - placement in the robot base frame; an offset error in the lift
    would show as a target off by the lift (> 200 mm)."""
    app, v = delta
    url = f"http://127.0.0.1:{app.server.get_port()}"
    with Client.connect(url) as cl:
        cl.wait_for_scene()
        cl.wait_for(lambda: "30" in cl.gizmos("minidelta"), what="gizmo")
        world = cl.pose("/robots/minidelta/links/30")
        root = np.asarray(v.view.root_handle.position)
        np.testing.assert_allclose(world[:3, 3], v.engine.poses()[30][:3, 3] + root, atol=1e-6)
        goal = world.copy()
        goal[:3, 3] += [0.01, 0.0, -0.01]
        cl.drag("/robots/minidelta/gizmos/30", [goal])
        wait_until(lambda: v.engine.target(30) is not None
                   and np.linalg.norm(v.engine.target(30)[:3, 3] - (goal[:3, 3] - root)) < 1e-9,
                   what="base-frame target")


def test_initial_camera_sees_the_whole_robot_from_three_quarters(delta):
    """Truth: pinhole projection with viser's default vertical fov (75 deg) and a 1400 x 900
    window: every drawn vertex at home projects inside the image and left of the GUI panel
    (the right 20 %), the robot spans more than a third of the image height (it fills the
    view), the camera looks down from the -y side (3/4 view); a connecting client is aimed at
    it (its camera messages carry the same pose)."""
    app, v = delta
    pos, look = app.camera.home_camera
    np.testing.assert_allclose(app.server.initial_camera.position, pos)
    pts = _world_points_at_home(v)
    z = look - pos
    z /= np.linalg.norm(z)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)  # down
    rel = pts - pos
    depth = rel @ z
    assert depth.min() > 0
    t = np.tan(np.radians(75.0) / 2)
    ndc_x = (rel @ x) / depth / (t * 1400 / 900)
    ndc_y = (rel @ y) / depth / t
    assert ndc_x.min() > -1.0 and ndc_x.max() < 1.0 - 2 * 0.2
    assert ndc_y.min() > -1.0 and ndc_y.max() < 1.0
    # it fills the view: more than 60 % of the uncovered width or of the height
    assert max((ndc_x.max() - ndc_x.min()) / 1.6, (ndc_y.max() - ndc_y.min()) / 2) > 0.6
    assert pos[1] < look[1] and pos[2] > look[2]
    url = f"http://127.0.0.1:{app.server.get_port()}"
    with Client.connect(url) as cl:
        cl.wait_for(lambda: "position" in cl.camera and np.allclose(cl.camera["position"], pos, atol=1e-6)
                    and np.allclose(cl.camera.get("look_at", (0, 0, 0)), look, atol=1e-6),
                    what="camera aimed", timeout=10)


def test_camera_frame_devices_get_the_latest_client_camera(delta):
    """Truth: the OpenGL camera axes of a viewer at (0, -1, 0.2) + look-at (0, 0, 0.2), z up:
    right = +x, up = +z, toward the viewer = -y (the camera sits on the -y side); the scene
    gives it to every serial sensor as base_R_camera (robots are placed by translation only)."""
    app, v = delta

    class CamSensor:
        R = None

        def set_camera(self, R, convention="opengl"):
            CamSensor.R = np.asarray(R)

    v.sensors[99] = CamSensor()
    try:
        url = f"http://127.0.0.1:{app.server.get_port()}"
        with Client.connect(url) as cl:
            cl.wait_for_scene()
            time.sleep(0.2)
            # viser reports OpenCV camera axes (x right, y down, z forward) as wxyz
            from scipy.spatial.transform import Rotation
            R_cv = np.stack([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]], axis=1)
            x, y, z, w = Rotation.from_matrix(R_cv).as_quat()
            cl.send({"type": "ViewerCameraMessage", "wxyz": [float(w), float(x), float(y), float(z)], "position": [0.0, -1.0, 0.2],
                     "fov": 1.3, "near": 0.01, "far": 100.0, "image_height": 900, "image_width": 1400,
                     "look_at": [0.0, 0.0, 0.2], "up_direction": [0.0, 0.0, 1.0]})
            want = np.stack([[1.0, 0, 0], [0, 0, 1.0], [0, -1.0, 0]], axis=1)  # GL: right, up, back
            wait_until(lambda: CamSensor.R is not None and np.allclose(CamSensor.R, want, atol=1e-6),
                       what="camera rotation passed on")
            np.testing.assert_allclose(app.camera.camera_R, want, atol=1e-6)
    finally:
        v.sensors.pop(99, None)


def test_warning_colour_tints_a_graphics_file_link(delta):
    """Truth: docs/app.md: a link more than 5 mm from its gizmo for 0.3 s is unreachable (red);
    the MiniDelta's link 1 is drawn from bras.nff (no generated body), so the file's mesh
    itself takes the warning colour (a halo when the file has its own colours), and its own
    colour again once reachable."""
    from cinegen_app.scene import meshes as M
    app, v = delta
    v.on_link_click(1)
    c = v.constraints[1]
    (mname, mh, color, mesh), = v.view.file_meshes[1]

    def shown():  # the colour the file is drawn in: its own tint, or the halo's when it has own colours
        if color is not None:
            return tuple(mh.color)
        h = v.view.halos.get(mname)
        return tuple(h.color) if h is not None and h.visible else None

    assert shown() == (tuple(color) if color is not None else None)
    far = v.engine.poses()[1].copy()
    far[:3, 3] += [0.0, 0.0, 0.5]  # half a metre above the motor: out of reach
    c.gizmo_sensor.push_matrix(far)
    wait_until(lambda: v.engine.target(1) is not None and abs(v.engine.target(1)[2, 3] - far[2, 3]) < 1e-9,
               what="far target")
    with app.build_lock:
        v.update_warnings(time.monotonic())
        v.update_warnings(time.monotonic() + 1.0)
    assert c.level == "unreachable" and shown() == tuple(M.ERROR_COLOR)
    v.remove_constraint(1)
    v.engine.reset()
    v.add_constraint(1, (), runtime=True)
    v.update_warnings(time.monotonic() + 2.0)
    assert shown() == (tuple(color) if color is not None else None)
    v.remove_constraint(1)


def test_publish_sets_exactly_the_nodes_that_moved(delta):
    """A batch sets the link nodes (and released gizmos) whose pose moved, so that their handles
    then hold the engine's poses, and reports how many; with nothing moved it sets none and
    reports 0 (no flush, and the publisher does not count it against the display rate)."""
    from cinegen_app.sensors.gizmo import matrix_to_quat_wxyz

    def moved_from(before_p, before_q, T):
        qe = matrix_to_quat_wxyz(T[:3, :3])
        return (np.abs(T[:3, 3] - before_p).max() > 1e-7
                or min(np.abs(qe - before_q).max(), np.abs(qe + before_q).max()) > 1e-7)

    app, v = delta
    wait_until(lambda: app.publish_once() == 0 and app.publish_once() == 0, what="idle publisher")
    v.engine.stop()
    try:
        with app.build_lock:  # the publisher thread waits: this thread's batch is the one
            q = v.engine.q
            q[0] += 0.05  # one motor: its arm moves, the rest of the tree does not
            v.engine.set_q(q, rezero=False)
            handles = dict(v.view.node_handles)
            handles["gizmo"] = v.constraints[30].handle
            before = {k: (handle_pos(h), np.array(h.wxyz, dtype=float)) for k, h in handles.items()}
            poses = v.engine.poses()
            poses["gizmo"] = poses[30]
            moved = [k for k in handles if moved_from(*before[k], poses[k])]
            n = app.publish_once()
            assert 0 < len(moved) < len(handles)
            assert n == len(moved)
            for k, h in handles.items():
                assert not moved_from(handle_pos(h), np.array(h.wxyz, dtype=float), poses[k]), k
            assert app.publish_once() == 0
    finally:
        v.engine.reset()
        v.engine.start()
