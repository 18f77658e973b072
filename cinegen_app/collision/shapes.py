"""Per-node collision shapes (capsules and spheres, node frame, SI): given, converted or fitted.

Where a node's shapes come from, first match wins (`node_shapes`):

1. the node's `collision` list (RAFF `collision { ... }` or URDF `<collision>`), as given;
2. its `visuals` (URDF-style placed primitives and meshes), each turned into one shape by
   `shape_from_visual`: a sphere stays a sphere, a cylinder becomes the capsule with the same
   axis, radius and length (it contains the cylinder), a box and a mesh become the enclosing
   capsule or sphere fitted to their vertices (`fit_points`);
3. its graphics files (`filenames`): the vertices of all files together, fitted;
4. otherwise the generated Kleinfinger geometry: one capsule per drawn body segment (the joint
   offset along z and the segments to each child's joint), the generated radius.

Fitting (`fit_points`): the principal axis a of the vertices (largest-variance direction of
their covariance, through the centroid c); radius R = largest distance of a vertex from that
axis; the segment [c + t0 a, c + t1 a] is the shortest one keeping every vertex within R:
t1 = max(t_i - sqrt(R^2 - rho_i^2)), t0 = min(t_i + sqrt(R^2 - rho_i^2)) (t_i the vertex's
coordinate along a, rho_i its distance from the axis). The capsule contains every vertex, hence
the vertices' convex hull (a capsule is convex), hence the mesh. It is compared with the
minimum enclosing sphere (trimesh's `minimum_nsphere`) and the one of smaller volume is kept.
"""

from __future__ import annotations

import math

import numpy as np

from ..model import CollisionShape, Obstacle, Robot, Visual
from ..rotations import rpy_to_matrix

__all__ = ["fit_capsule", "fit_sphere", "fit_points", "shape_from_visual", "generated_shapes",
           "node_shapes", "shape_volume", "transform_shape", "obstacle_pose", "obstacle_size",
           "ShapeError"]


class ShapeError(ValueError):
    """A collision shape or obstacle that cannot be used (names the node or obstacle)."""


def shape_volume(shape: CollisionShape) -> float:
    """Volume (m^3) of a capsule or sphere."""
    r = shape.radius
    L = float(np.linalg.norm(np.subtract(shape.p2, shape.p1))) if shape.kind == "capsule" else 0.0
    return math.pi * r * r * L + 4.0 / 3.0 * math.pi * r ** 3


def _tuple(v) -> tuple[float, float, float]:
    return (float(v[0]), float(v[1]), float(v[2]))


def fit_capsule(points) -> CollisionShape:
    """The capsule along the points' principal axis that encloses them all (see the module)."""
    P = np.asarray(points, dtype=float).reshape(-1, 3)
    if not len(P) or not np.isfinite(P).all():
        raise ShapeError("cannot fit a capsule: no points or non-finite points")
    c = P.mean(axis=0)
    X = P - c
    if len(P) > 1:
        w, V = np.linalg.eigh(X.T @ X)
        a = V[:, int(np.argmax(w))]
    else:
        a = np.array([0.0, 0.0, 1.0])
    t = X @ a
    rho = np.linalg.norm(X - t[:, None] * a, axis=1)
    R = float(rho.max())
    h = np.sqrt(np.maximum(R * R - rho * rho, 0.0))
    t1 = float(np.max(t - h))
    t0 = float(np.min(t + h))
    if t1 < t0:  # a short blob: every vertex is within R of one point of the axis
        t0 = t1 = 0.5 * (t0 + t1)
        R = float(np.max(np.linalg.norm(X - t0 * a, axis=1)))
    R *= 1.0 + 1e-9  # round-off: vertices on the surface count as inside
    return CollisionShape("capsule", _tuple(c + t0 * a), _tuple(c + t1 * a), R)


def fit_sphere(points) -> CollisionShape:
    """The minimum enclosing sphere of the points (trimesh.nsphere.minimum_nsphere)."""
    import trimesh

    P = np.asarray(points, dtype=float).reshape(-1, 3)
    if not len(P) or not np.isfinite(P).all():
        raise ShapeError("cannot fit a sphere: no points or non-finite points")
    if len(P) == 1:
        return CollisionShape("sphere", _tuple(P[0]), _tuple(P[0]), 0.0)
    centre, radius = trimesh.nsphere.minimum_nsphere(P)
    radius = float(max(radius, np.max(np.linalg.norm(P - centre, axis=1)))) * (1.0 + 1e-9)
    return CollisionShape("sphere", _tuple(centre), _tuple(centre), radius)


def fit_points(points) -> CollisionShape:
    """Enclosing capsule or sphere, whichever has the smaller volume."""
    cap = fit_capsule(points)
    sph = fit_sphere(points)
    return cap if shape_volume(cap) <= shape_volume(sph) else sph


def _placement(xyz, rpy) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = rpy_to_matrix(rpy)
    T[:3, 3] = xyz
    return T


def transform_shape(shape: CollisionShape, T) -> CollisionShape:
    """The shape moved by the rigid transform T (4x4)."""
    T = np.asarray(T, dtype=float)
    p1 = T[:3, :3] @ np.asarray(shape.p1) + T[:3, 3]
    p2 = T[:3, :3] @ np.asarray(shape.p2) + T[:3, 3]
    return CollisionShape(shape.kind, _tuple(p1), _tuple(p2), shape.radius, shape.line)


def _visual_points(visual: Visual) -> np.ndarray:
    """Vertices (visual frame, m) of a box or mesh visual."""
    if visual.kind == "box":
        sx, sy, sz = (0.5 * float(s) for s in visual.size)
        return np.array([[x, y, z] for x in (-sx, sx) for y in (-sy, sy) for z in (-sz, sz)])
    from ..geometry.meshes import load_mesh  # trimesh loading, our NFF reader

    mesh = load_mesh(visual.filename, 1.0)
    return np.asarray(mesh.vertices, dtype=float) * np.asarray(visual.scale, dtype=float)


def shape_from_visual(visual: Visual) -> CollisionShape:
    """One enclosing capsule or sphere of a visual, in the node frame."""
    T = _placement(visual.xyz, visual.rpy)
    if visual.kind == "sphere":
        s = CollisionShape("sphere", (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), float(visual.size[0]))
    elif visual.kind == "cylinder":
        radius, length = float(visual.size[0]), float(visual.size[1])
        s = CollisionShape("capsule", (0.0, 0.0, -0.5 * length), (0.0, 0.0, 0.5 * length), radius)
    elif visual.kind in ("box", "mesh"):
        s = fit_points(_visual_points(visual))
    else:
        raise ShapeError(f"visual kind {visual.kind!r} has no collision approximation")
    return transform_shape(s, T)


def _child_segment(child) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """pred-frame points O, O + epsilon z, O + epsilon z + d (cos gamma, sin gamma, 0)."""
    g, e, d = float(child.gamma), float(child.epsilon), float(child.d)
    p1 = np.array([0.0, 0.0, e])
    return np.zeros(3), p1, p1 + np.array([d * math.cos(g), d * math.sin(g), 0.0])


def generated_shapes(robot: Robot, node_id: int, radius: float) -> list[CollisionShape]:
    """Capsules of the generated geometry's body segments (node frame, m)."""
    node = robot.node(node_id)
    segs: list[tuple[np.ndarray, np.ndarray]] = []
    r = float(getattr(node, "r", 0.0)) if node_id != 0 else 0.0
    if getattr(node, "joint", "fixed") != "prismatic" and abs(r) > 1e-9:
        segs.append((np.array([0.0, 0.0, -r]), np.zeros(3)))
    for cid in robot.children(node_id):
        pts = _child_segment(robot.node(cid))
        segs.extend(zip(pts[:-1], pts[1:]))
    return [CollisionShape("capsule", _tuple(a), _tuple(b), float(radius))
            for a, b in segs if np.linalg.norm(b - a) > 1e-9]


def default_radius(robot: Robot) -> float:
    """The generated geometry's capsule radius (about 2.5 % of the robot's size)."""
    from ..geometry.meshes import geometry_radius, robot_extent

    return geometry_radius(robot_extent(robot))


def node_shapes(robot: Robot, radius: float | None = None) -> dict[int, list[CollisionShape]]:
    """{node id: shapes in the node frame} for every node that has any (base included)."""
    out: dict[int, list[CollisionShape]] = {}
    ids = [0] + sorted(robot.links) + sorted(robot.frames)
    for nid in ids:
        node = robot.node(nid)
        where = "base" if nid == 0 else f"node {nid}"
        try:
            if node.collision:
                shapes = [CollisionShape(s.kind, _tuple(s.p1), _tuple(s.p2 if s.kind == "capsule" else s.p1),
                                         float(s.radius), s.line) for s in node.collision]
            elif node.visuals:
                shapes = [shape_from_visual(v) for v in node.visuals]
            elif node.filenames:
                from ..geometry.meshes import load_mesh
                pts = np.vstack([np.asarray(load_mesh(f, node.mesh_scale).vertices) for f in node.filenames])
                shapes = [fit_points(pts)]
            else:
                if radius is None:
                    radius = default_radius(robot)
                shapes = generated_shapes(robot, nid, radius)
        except (OSError, ValueError) as e:
            raise ShapeError(f"robot {robot.name!r} {where}: {e}") from e
        for s in shapes:
            if s.kind not in ("capsule", "sphere") or not (s.radius >= 0.0) or not np.isfinite(
                    np.r_[s.p1, s.p2, s.radius]).all():
                raise ShapeError(f"robot {robot.name!r} {where} (line {s.line}): bad collision shape {s}")
        if shapes:
            out[nid] = shapes
    return out


def obstacle_pose(ob: Obstacle) -> np.ndarray:
    """3x4 placement of an obstacle in the robot's base frame."""
    T = _placement(ob.xyz, ob.rpy)
    return T[:3]


def obstacle_size(ob: Obstacle) -> np.ndarray:
    """(3,) packed size: box half extents; sphere (radius, 0, 0); capsule (half length, radius, 0)."""
    need = {"box": 3, "sphere": 1, "capsule": 2}
    if ob.kind not in need:
        raise ShapeError(f"obstacle {ob.id} (line {ob.line}): unknown kind {ob.kind!r}")
    size = tuple(float(s) for s in ob.size)
    if len(size) != need[ob.kind] or not all(math.isfinite(s) and s > 0.0 for s in size):
        raise ShapeError(f"obstacle {ob.id} (line {ob.line}): {ob.kind} needs {need[ob.kind]} positive "
                         f"size value(s), got {ob.size}")
    if ob.kind == "box":
        return 0.5 * np.array(size)
    if ob.kind == "sphere":
        return np.array([size[0], 0.0, 0.0])
    return np.array([0.5 * size[0], size[1], 0.0])
