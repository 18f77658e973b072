"""Collision shapes: fitted capsules enclose every vertex; generated capsules follow the structure."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import trimesh
from hypothesis import given, settings
from hypothesis import strategies as st

from cinegen_app.collision.shapes import (ShapeError, fit_capsule, fit_points, node_shapes,
                                          obstacle_size, shape_from_visual)
from cinegen_app.kinematics import Kinematics
from cinegen_app.model import Obstacle, Visual
from cinegen_app.raff.parser import load_raff

ROBOTS = Path(__file__).resolve().parents[2] / "robots"


def _inside(shape, pts, tol=1e-9):
    p1, p2 = np.asarray(shape.p1), np.asarray(shape.p2)
    v = p2 - p1
    L2 = float(v @ v)
    t = np.clip((pts - p1) @ v / L2, 0.0, 1.0) if L2 > 0 else np.zeros(len(pts))
    d = np.linalg.norm(pts - (p1 + t[:, None] * v), axis=1)
    return bool(np.all(d <= shape.radius + tol)), d


def _random_transform(seed):
    rng = np.random.default_rng(seed)
    T = trimesh.transformations.random_rotation_matrix(rng.random(3))
    T[:3, 3] = rng.uniform(-1, 1, 3)
    return T


@settings(max_examples=40, deadline=None)
@given(st.sampled_from(["box", "cylinder", "sphere", "cloud", "bunch"]), st.integers(0, 10_000),
       st.floats(0.01, 0.3), st.floats(0.01, 0.6))
def test_fitted_shape_encloses_every_vertex(kind, seed, a, b):
    if kind == "box":
        m = trimesh.creation.box(extents=[a, b, 0.5 * (a + b)])
        pts = m.vertices
    elif kind == "cylinder":
        pts = trimesh.creation.cylinder(radius=a, height=b).vertices
    elif kind == "sphere":
        pts = trimesh.creation.icosphere(radius=a).vertices
    elif kind == "cloud":
        pts = np.random.default_rng(seed).normal(size=(200, 3)) * [a, b, 0.1]
    else:
        pts = np.random.default_rng(seed).uniform(-a, a, size=(5, 3))
    pts = trimesh.transform_points(pts, _random_transform(seed))
    for shape in (fit_capsule(pts), fit_points(pts)):
        ok, d = _inside(shape, pts)
        assert ok, (shape, d.max())


def test_fitted_capsule_of_a_long_cylinder_is_tight_and_along_its_axis():
    m = trimesh.creation.cylinder(radius=0.02, height=0.3, sections=64)
    s = fit_capsule(m.vertices)
    assert s.radius == pytest.approx(0.02, rel=1e-3)
    axis = np.subtract(s.p2, s.p1)
    assert abs(abs(axis[2]) - np.linalg.norm(axis)) < 1e-9  # along z
    assert np.linalg.norm(axis) <= 0.3 + 1e-9


def test_visual_primitives_are_enclosed():
    cyl = Visual(kind="cylinder", size=(0.05, 0.2), xyz=(0.1, 0.0, 0.2), rpy=(0.3, 0.2, 0.1))
    box = Visual(kind="box", size=(0.1, 0.2, 0.4), xyz=(0.0, 0.3, 0.0), rpy=(1.0, 0.0, 0.5))
    for vis, mesh in ((cyl, trimesh.creation.cylinder(radius=0.05, height=0.2)),
                      (box, trimesh.creation.box(extents=(0.1, 0.2, 0.4)))):
        T = trimesh.transformations.euler_matrix(*vis.rpy, axes="sxyz")
        T[:3, 3] = vis.xyz
        pts = trimesh.transform_points(mesh.vertices, T)
        assert _inside(shape_from_visual(vis), pts)[0]
    sph = shape_from_visual(Visual(kind="sphere", size=(0.07,), xyz=(1.0, 2.0, 3.0)))
    assert sph.kind == "sphere" and sph.radius == 0.07 and sph.p1 == (1.0, 2.0, 3.0)


def test_mesh_visual_is_fitted_from_its_file(tmp_path):
    mesh = trimesh.creation.capsule(height=0.4, radius=0.05)
    f = tmp_path / "part.stl"
    mesh.export(f)
    shape = shape_from_visual(Visual(kind="mesh", filename=f, scale=(1.0, 1.0, 1.0)))
    assert _inside(shape, mesh.vertices)[0]
    assert shape.radius == pytest.approx(0.05, rel=0.02)


def test_generated_panda_capsules_join_at_the_joints():
    robot = load_raff(ROBOTS / "panda.raff").robots["panda"]
    kin = Kinematics(robot)
    shapes = node_shapes(robot)
    poses = kin.forward(kin.home())
    # every child segment ends where the child's own offset capsule starts (its joint point)
    for nid, lst in shapes.items():
        for s in lst:
            assert s.kind == "capsule" and s.radius > 0
    ends = {tuple(np.round(poses[n][:3, :3] @ np.asarray(s.p2) + poses[n][:3, 3], 9))
            for n, lst in shapes.items() for s in lst}
    starts = [poses[n][:3, :3] @ np.asarray(s.p1) + poses[n][:3, 3] for n, lst in shapes.items() for s in lst]
    # each capsule's start is the previous capsule's end or a joint point on the base axis
    for p in starts:
        assert tuple(np.round(p, 9)) in ends or np.allclose(p[:2], 0.0, atol=1e-9)


def test_given_shapes_win_and_bad_ones_are_named():
    from cinegen_app.model import CollisionShape
    robot = load_raff(ROBOTS / "panda.raff").robots["panda"]
    robot.links[3].collision = [CollisionShape("sphere", (0.0, 0.0, 0.1), (0.0, 0.0, 0.0), 0.05, line=12)]
    assert node_shapes(robot)[3][0].kind == "sphere"
    robot.links[3].collision = [CollisionShape("sphere", (0.0, 0.0, float("nan")), (0, 0, 0), 0.05, line=12)]
    with pytest.raises(ShapeError, match="node 3.*line 12"):
        node_shapes(robot)


def test_obstacle_sizes_are_checked():
    assert np.allclose(obstacle_size(Obstacle(1, "box", (0.2, 0.4, 0.6))), [0.1, 0.2, 0.3])
    assert np.allclose(obstacle_size(Obstacle(2, "capsule", (0.4, 0.05))), [0.2, 0.05, 0.0])
    with pytest.raises(ShapeError, match="obstacle 3 \\(line 7\\)"):
        obstacle_size(Obstacle(3, "sphere", (-1.0,), line=7))


def test_warmup_compiles_every_kernel():
    from cinegen_app.collision import projection, rows, warmup
    warmup()
    for f in (rows.collision_rows, projection.project_step):  # the callees compile inside them
        assert f.signatures  # compiled for the float64 arrays the solver passes
