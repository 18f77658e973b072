"""Plates and parallelograms of the parallel robots, from the model and as a client sees them.

Truths: the Kinematics forward kinematics at home and after a drag (attachment points = the
origins of the nodes the files' comments name: the MiniDelta's wrists 5, 32, 33 and motors 1,
11, 21; the Stewart platform's hinges 16, 72..76 and base hinges 11..61), the files' published
radii (33.198 / 132.011 mm, 120 / 200 mm), the Delta's parallelogram property (the elbow axis
stays parallel to the motor axis)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import viser

import polling
from cinegen_app import Kinematics, load_raff
from cinegen_app.client import Client
from cinegen_app.geometry import plates as PL

REPO = Path(__file__).resolve().parents[2]
CASES = {
    "minidelta": {"platform": (5, [5, 32, 33], 30, 0.0331976404784035),
                  "base": [1, 11, 21], "base_radius": 0.132011139050208},
    "stewart": {"platform": (16, [16, 72, 73, 74, 75, 76], 70, 0.120),
                "base": [11, 21, 31, 41, 51, 61], "base_radius": 0.200},
}
H = 0.004  # plate thickness used by the tests, m


def robot_of(name):
    return load_raff(REPO / "robots" / f"{name}.raff").robots[name]


def slab_points(points, normal, h):
    return np.vstack([points + 0.5 * h * normal, points - 0.5 * h * normal])


def same_sets(a, b, tol=1e-9):
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if a.shape != b.shape:
        return False
    d = np.linalg.norm(a[:, None, :] - b[None, :, :], axis=2)
    return bool(np.all(d.min(axis=1) < tol) and np.all(d.min(axis=0) < tol))


@pytest.mark.parametrize("name", sorted(CASES))
def test_plate_vertices_are_the_attachment_points(name):
    case = CASES[name]
    robot = robot_of(name)
    kin = Kinematics(robot)
    poses = kin.forward(kin.home())  # independent of plates.py: the tree's own FK
    plates = {p.kind: p for p in PL.robot_plates(robot, kin, H)}
    body, nodes, centre, radius = case["platform"]
    plate = plates["platform"]
    assert plate.node == body
    world = (poses[body] @ np.c_[plate.mesh.vertices, np.ones(len(plate.mesh.vertices))].T).T[:, :3]
    attach = np.array([poses[n][:3, 3] for n in nodes])
    n_world = poses[body][:3, :3] @ plate.normal
    assert same_sets(world, slab_points(attach, n_world, H))
    # the points lie on the published circle around the platform centre, in its plane
    rel = attach - poses[centre][:3, 3]
    assert np.allclose(np.linalg.norm(rel, axis=1), radius, atol=1e-9)
    assert np.allclose(rel @ n_world, 0.0, atol=1e-9)
    base = plates["base"]
    assert base.node == 0
    battach = np.array([poses[n][:3, 3] for n in case["base"]])
    assert same_sets(base.mesh.vertices, slab_points(battach, base.normal, H))
    assert np.allclose(np.linalg.norm(battach[:, :2], axis=1), case["base_radius"], atol=1e-9)


@pytest.mark.parametrize("name", ["fourbar", "panda"])
def test_no_plate_without_a_platform(name):
    """Truth: the four-bar's loop closes on one link (a collinear pair, no plate) and the
    Panda has no loop: nothing to draw as a plate or a parallelogram."""
    robot = robot_of(name)
    kin = Kinematics(robot)
    assert PL.robot_plates(robot, kin, H) == []
    assert PL.parallelograms(robot, 0.003) == []


def test_plate_margin_rounds_the_outline_around_the_points():
    """Truth: geometry: with a margin m every vertex lies half the thickness off the points'
    plane and exactly m from the nearest point in it; every point is inside the outline."""
    tri = np.array([[0, 0, 0], [0.1, 0, 0], [0, 0.1, 0]], dtype=float)
    mesh, normal = PL.plate_mesh(tri, H, margin=0.01)
    v = np.asarray(mesh.vertices)
    assert np.allclose(np.abs(v @ normal), H / 2)
    d = np.linalg.norm(v[:, None, :2] - tri[None, :, :2], axis=2).min(axis=1)
    assert np.allclose(d, 0.01)
    assert mesh.is_watertight and np.all(mesh.contains(tri))


def test_plate_mesh_rejects_collinear_points_and_hulls_a_solid():
    """Truth: geometry: three collinear points span no plate; a tetrahedron's hull keeps its
    four corners."""
    assert PL.plate_mesh(np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0]], dtype=float), H) is None
    tet = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], dtype=float)
    mesh, normal = PL.plate_mesh(tet, H)
    assert normal is None and same_sets(mesh.vertices, tet)


def test_delta_forearms_are_recognised_as_parallelograms():
    """Truth: robots/minidelta.raff's arms: the Tsai-equivalent chains 2-3-4-5, 12-13-14-15,
    22-23-24-25 with a 232 mm forearm; by FK at a moved q the elbow axis z(2) stays parallel
    to the motor axis z(1), so both bars keep the forearm's length and direction."""
    robot = robot_of("minidelta")
    kin = Kinematics(robot)
    found = PL.parallelograms(robot, 0.003)
    assert [(b.node, b.axis_node) for b in found] == [(3, 2), (13, 12), (23, 22)]
    assert all(abs(b.length - 0.232) < 1e-12 for b in found)
    q = kin.home() + np.random.default_rng(1).normal(scale=0.2, size=len(kin.joints))
    poses = kin.forward(q)
    for b in found:
        a, c = b.poses(poses)
        z_elbow = poses[b.axis_node][:3, 2]
        assert np.allclose(np.cross(z_elbow, poses[b.axis_node - 1][:3, 2]), 0.0, atol=1e-12)
        assert np.allclose(a[:3, 3] - c[:3, 3], 2 * b.half_width * z_elbow, atol=1e-12)
        assert np.allclose(a[:3, :3], poses[b.node][:3, :3]) and np.allclose(c[:3, :3], poses[b.node][:3, :3])


def test_plate_moves_with_the_platform_in_the_client():
    """Truth: FK of the engine's q after a 20 mm platform drag: the plate the client draws
    (its node's world pose times its vertices) still goes through the wrists 5, 32, 33."""
    from cinegen_app.scene.app import App, Source

    path = REPO / "robots" / "minidelta.raff"
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    app = App(server, [Source("minidelta.raff", path, load_raff(path))], rate=500, watch=False)
    try:
        v = app.robots[0]
        with Client.connect(f"http://127.0.0.1:{server.get_port()}") as cl:
            cl.wait_for_scene()
            name = "/robots/minidelta/links/5/geom/plate"
            polling.wait_until(lambda: cl.has_node(name), 10, "plate node")
            giz = "/robots/minidelta/gizmos/30"
            start = cl.pose(giz)
            goal = start.copy()
            goal[:3, 3] += [0.02, -0.01, 0.01]
            cl.drag(giz, [start + (goal - start) * k / 10 for k in range(1, 11)], interval=0.02)
            poses = polling.wait_until(
                lambda: (np.linalg.norm(v.engine.poses()[30][:3, 3] + v.offset - goal[:3, 3]) < 1e-4
                         and v.engine.stats.idle and v.engine.poses()), 10, "platform at the goal")
            T = np.eye(4)
            T[:3, 3] = v.offset
            attach = np.array([(T @ poses[n])[:3, 3] for n in (5, 32, 33)])
            plate = next(p for p in PL.robot_plates(v.robot, v.kin, 1.0) if p.kind == "platform")
            n_world = poses[5][:3, :3] @ plate.normal
            h, margin = 1.2 * v.view.radius, 2.5 * v.view.radius  # what the robot view draws

            def drawn_matches():
                verts = np.asarray(cl.node(name).props["vertices"], dtype=float).reshape(-1, 3)
                world = (cl.pose(name) @ np.c_[verts, np.ones(len(verts))].T).T[:, :3]
                # every vertex: half the thickness off the wrists' plane, `margin` from a wrist in it
                off = (world - attach[0]) @ n_world
                inplane = world - np.outer(off, n_world)
                d = np.linalg.norm(inplane[:, None, :] - attach[None, :, :], axis=2).min(axis=1)
                return (np.allclose(np.abs(off), h / 2, atol=1e-5)  # float32 on the wire
                        and np.allclose(d, margin, atol=1e-5))
            polling.wait_until(drawn_matches, 10, "the drawn plate through the moved wrists")
            assert np.linalg.norm(attach.mean(axis=0) - (start[:3, 3])) > 0.015  # it really moved
    finally:
        app.close()
        server.stop()
