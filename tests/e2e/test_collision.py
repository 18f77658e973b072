"""Collision avoidance and singularities ahead through the headless client.

`cinegen serve robots/panda-table.raff` (the Panda with a box on the table): the flange dragged
down into the box stops with the hand at the margin and never penetrates. Truth: the published
link poses (world frame, from the client) carrying the robot's capsules, and the box from the
file, their distances by brute-force sampling of each capsule's segment in numpy (neither the
app's kinematics nor its distance kernels).

`cinegen serve robots/puma560.raff`: the tool dragged toward the wrist singularity (q5 -> 0): the
Singularity panel warns before sigma_min crosses the threshold; in "stop at the threshold" it
never does and the joints stay slow. sigma_min from joint values recovered from the published
poses (Khalil-Kleinfinger, tests/truth.py) and the node Jacobian.
"""

from __future__ import annotations

import time

import numpy as np
import pytest

from cinegen_app.client import Client
from cinegen_app.collision import node_shapes
from cinegen_app.library import robots_dir
from cinegen_app.safety import MODES
from cinegen_app.testing import ServerProcess

pytestmark = pytest.mark.e2e

ROOT = "/robots/panda"
MARGIN = 0.010
THRESHOLD = 0.02  # the guard's hard threshold on sigma_min


def _serve(name):
    srv = ServerProcess([robots_dir() / f"{name}.raff"])
    try:
        yield srv
    finally:
        srv.stop()


@pytest.fixture(scope="module")
def table_server():
    yield from _serve("panda-table")


@pytest.fixture(scope="module")
def puma_server():
    yield from _serve("puma560")


def _box_distance(points: np.ndarray, half: np.ndarray) -> np.ndarray:
    """Signed distance of points (box frame) to an axis-aligned box (closed form per point)."""
    q = np.abs(points) - half
    outside = np.linalg.norm(np.maximum(q, 0.0), axis=1)
    inside = np.minimum(np.max(q, axis=1), 0.0)
    return outside + inside


def _shape_box_distances(c: Client, shapes, box_T: np.ndarray, half: np.ndarray) -> dict[int, float]:
    """Per node, the smallest surface distance of its capsules to the box (sampled segments)."""
    base = c.pose(f"{ROOT}/base")
    inv_box = np.linalg.inv(base @ box_T)
    out = {}
    t = np.linspace(0.0, 1.0, 2001)[:, None]
    for nid, shp in shapes.items():
        name = f"{ROOT}/base" if nid == 0 else f"{ROOT}/links/{nid}"
        if not c.has_node(name):
            continue
        T = inv_box @ c.pose(name)
        best = np.inf
        for s in shp:
            p1 = T[:3, :3] @ np.asarray(s.p1) + T[:3, 3]
            p2 = T[:3, :3] @ np.asarray(s.p2 if s.kind == "capsule" else s.p1) + T[:3, 3]
            pts = p1 + t * (p2 - p1)
            best = min(best, float(_box_distance(pts, half).min()) - s.radius)
        out[nid] = best
    return out


def test_collision_gui_and_scene(table_server):
    with Client.connect(table_server.url) as c:
        c.wait_for_scene()
        labels = c.gui_labels()
        for label in ("Collision avoidance", "Margin (mm)", "Influence distance (mm)", "Show collision shapes",
                      "Obstacle shape", "Obstacle size (mm)", "Add obstacle", "Near a singularity"):
            assert label in labels
        assert tuple(c.gui("Near a singularity").props["options"]) == MODES
        c.wait_for(lambda: c.has_node(f"{ROOT}/obstacles/1/mesh") and c.has_node(f"{ROOT}/collision/closest"),
                   what="the file's box and the closest-pair line")
        c.press("Add obstacle")
        c.wait_for(lambda: c.has_node(f"{ROOT}/obstacles/2/mesh"), what="a second obstacle")
        c.press("Delete obstacle 2")
        c.wait_for(lambda: not c.has_node(f"{ROOT}/obstacles/2/mesh"), what="the obstacle deleted")


def test_drag_hand_into_the_box_stops_at_the_margin_without_penetrating(table_server, robot_model):
    robot = robot_model("panda-table")
    box = robot.obstacles[0]
    box_T = np.eye(4)
    box_T[:3, 3] = box.xyz
    half = np.asarray(box.size) / 2
    shapes = node_shapes(robot)
    gizmo = f"{ROOT}/gizmos/8"
    with Client.connect(table_server.url) as c:
        c.wait_for_scene()
        c.press("Reset to home")
        time.sleep(0.5)
        start = c.pose(gizmo)
        c.drag_start(gizmo)
        worst = np.inf
        for i in range(80):  # 40 cm down (the box top is 15 cm below the hand at home), 10 cm ahead
            P = start.copy()
            P[2, 3] -= 0.005 * (i + 1)
            P[0, 3] += 0.00125 * (i + 1)
            c.drag_update(gizmo, P)
            time.sleep(0.03)
            worst = min(worst, min(_shape_box_distances(c, shapes, box_T, half).values()))
        deadline = time.monotonic() + 3.0
        while time.monotonic() < deadline:
            time.sleep(0.05)
            worst = min(worst, min(_shape_box_distances(c, shapes, box_T, half).values()))
        c.drag_end(gizmo)
        d = _shape_box_distances(c, shapes, box_T, half)
    assert worst > 0.0  # nothing ever penetrated the box
    assert worst > MARGIN - 1e-3  # nor came inside the margin (sampling error << 1 mm)
    closest = min(d.values())
    assert closest < MARGIN + 1e-3  # pressed down to the margin: it stops within margin + 1 mm


def _sigma(kin, joints, q_ids):
    q = np.array([joints[j] for j in q_ids])
    return float(np.linalg.svd(kin.jacobian(q, 7), compute_uv=False)[-1]), q


def test_puma_wrist_warned_before_the_singularity_and_stopped_at_the_threshold(puma_server, robot_model,
                                                                               joints_from_poses):
    from cinegen_app.kinematics import Kinematics

    robot = robot_model("puma560")
    kin = Kinematics(robot)
    root = "/robots/puma560"
    gizmo = f"{root}/gizmos/7"
    home = kin.home()
    j5 = kin.joint_index[5]
    with Client.connect(puma_server.url) as c:
        c.wait_for_scene()
        c.set_value("Near a singularity", "stop at the threshold")
        c.press("Reset to home")
        time.sleep(0.5)
        base = c.pose(f"{root}/base")
        c.drag_start(gizmo)
        warned_at_sigma = None
        sigmas, stamps, qs = [], [], []
        for i in range(100):  # the tool pose of q5 going from home to 0 (and beyond) in 5 s
            q = home.copy()
            q[j5] = home[j5] * (1.0 - 1.3 * (i + 1) / 100)
            c.drag_update(gizmo, base @ kin.forward(q)[7])
            time.sleep(0.05)
            joints = joints_from_poses(robot, c.poses(), root)
            s, q_now = _sigma(kin, joints, kin.joints)
            sigmas.append(s), stamps.append(time.monotonic()), qs.append(q_now)
            amber = _bar_color(c) in ("orange", "red") and any("singular" in t for t in c.gui_texts())
            texts = [t for t in c.gui_texts() if "node" in t]
            if warned_at_sigma is None and amber:
                warned_at_sigma = s
        c.drag_end(gizmo)
    sig = np.array(sigmas)
    assert warned_at_sigma is not None and warned_at_sigma > THRESHOLD, (sigmas, texts)  # warned first
    assert sig.min() > THRESHOLD * 0.9  # stopped at the threshold (never well below it)
    qv = np.array(qs)
    speeds = np.abs(np.diff(qv, axis=0)).max(axis=1) / np.diff(np.array(stamps))
    assert speeds.max() < 3.0  # rad/s: no joint whips


def _bar_color(c) -> str | None:
    """The Singularity bar's colour (the only progress bar of the GUI)."""
    bars = [g for g in c.gui_components() if "Progress" in g.type]
    return bars[0].props.get("color") if bars else None
