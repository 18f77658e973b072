"""In-process scene sessions shared by the tests in tests/app: the MiniDelta and the four-bar on a
viser server on a free port (the four-bar with one connected client), and their helpers; `linked_session`, a robot served with the in-process sim robot link."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import viser

import polling
from cinegen_app import load_raff
from cinegen_app.client import Client
from cinegen_app.scene.app import App, Source

REPO = Path(__file__).resolve().parents[1]
MINIDELTA = REPO / "robots" / "minidelta.raff"
FOURBAR = REPO / "robots" / "fourbar.raff"
#: The four-bar with a 500 mm rocker: ground 200, crank 60, coupler 180 cannot reach it.
UNCLOSABLE = ("parameters { d 150 }", "parameters { d 500 }")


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


def world_points_at_home(v):
    """Every drawn vertex at home in the world, from the RAFF file independently of the scene:
    graphics files loaded again with trimesh, generated geometry of nodes without a file, all
    placed by kin.forward(home) and the robot's placement frame."""
    from cinegen_app import Kinematics
    from cinegen_app.geometry import meshes as M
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


@pytest.fixture(scope="module")
def fb():
    """(app, its four-bar LiveRobot, a connected Client)."""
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


def linked_session(path, robot: str, initial, rate: float = 500, latency: float = 0.02, link_args=None,
                   link_kwargs=None, **app_kwargs):
    """Generator for a module fixture: `path`'s robot `robot` served by an App with the
    in-process sim robot link (started at `initial`, SI) and one connected client; yields (app,
    live robot, link, client), then closes all. `link_args`: more `--driver sim` options
    (thermal_time...), `link_kwargs`: more `make_link` keywords (gravity...)."""
    from argparse import Namespace

    from cinegen_app.kinematics import Kinematics
    from cinegen_app.robot import joint_limits, make_link

    doc = load_raff(path)
    model = doc.robots[robot]
    kin = Kinematics(model)
    limits = joint_limits(model, kin)
    options = Namespace(driver="sim", latency=latency, command_rate=100.0, **(link_args or {}))
    link = make_link(options, robot, limits, initial=initial, **(link_kwargs or {}))
    link.start()
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    app = App(server, [Source(Path(path).name, path, doc)], rate=rate, watch=False, links={robot: link}, **app_kwargs)
    client = Client.connect(f"http://127.0.0.1:{server.get_port()}")
    client.wait_for_scene()
    try:
        yield app, app.robots[0], link, client
    finally:
        client.close()
        link.stop_and_close()
        app.close()
        server.stop()
