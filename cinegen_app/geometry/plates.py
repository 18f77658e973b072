"""Parallel mechanisms drawn as they are built: platform and base plates, Delta parallelograms.

Plates (`robot_plates`). A loop constraint joins two nodes; each lies on a rigid body (the node
itself when its joint moves, else the body of its antecedent: frames and fixed links ride on
their antecedent). A body on which two or more loops close is a platform; its attachment points
are the origins of the loop nodes on it plus the body's own origin (where the tree chain that
carries the platform reaches it: the MiniDelta's arm 1 wrist, the Stewart platform's leg 1
hinge). The base plate goes through the origins of the base's movable children (where the legs
start), for a robot with loops and at least three legs. Each plate is the convex hull of its
points: a slab of the given thickness centred on their plane when they are coplanar (the usual
case), else the solid hull. Collinear points (a planar four-bar) make no plate.

Parallelograms (`parallelograms`). No RAFF keyword says "this is a parallelogram": the Delta's
forearms are modelled by their Tsai equivalent (an RUU chain, robots/minidelta.raff), and that
structure is recognised: four revolute links j1 -> j2 -> j3 -> j4, j1 parallel to its revolute
antecedent (alpha 0), j2 a second U-joint axis through the same point (alpha ±90°, d 0), j3 the
forearm (alpha 0, d = L > 0), j4 the wrist's second axis through j3's origin (alpha = -alpha(j2),
d 0), in a robot with loops. The forearm (j2's body, its origin to j3's) is then drawn as two
bars offset by ±width/2 along the elbow axis z(j1), which stays parallel to the motor axis; the
bars' poses follow from the link poses (`Parallelogram.poses`).

Everything is returned in SI, as trimesh meshes in the frame of the node they hang on; the
scene adds them (robot view: plates under the node, hidden like the generated geometry).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh

from . import meshes

#: Default plate colour (RGB) when no frame on the platform has a colour.
PLATE_COLOR = (200, 200, 205)
#: Parallelogram width as a fraction of the forearm length (a typical Delta's proportion).
PARALLELOGRAM_WIDTH = 0.25
_ANGLE_TOL = 1e-6  # rad
_LEN_TOL = 1e-9  # m


@dataclass
class Plate:
    """One plate: `mesh` in the frame of `node`; `points` (k, 3) the attachment points in that
    frame, `nodes` the nodes they are the origins of, `margin` how far the outline reaches
    beyond them, `normal` the plate's unit normal."""

    node: int
    kind: str  # "platform" | "base"
    mesh: trimesh.Trimesh
    points: np.ndarray
    nodes: list[int]
    margin: float
    normal: np.ndarray | None  # None for a non-planar hull
    thickness: float
    color: tuple[int, int, int]


@dataclass
class Parallelogram:
    """A Delta forearm as two parallel bars: `mesh` is one bar in the frame of `node` (j2 above),
    shifted by ±half_width along the z axis of `axis_node` (j1) for the two bars."""

    node: int
    axis_node: int
    half_width: float
    length: float
    mesh: trimesh.Trimesh

    def poses(self, poses: dict) -> tuple[np.ndarray, np.ndarray]:
        """base_T_bar of the two bars from the link poses {node: base_T_node}."""
        T = np.asarray(poses[self.node], dtype=float)
        z = np.asarray(poses[self.axis_node], dtype=float)[:3, 2]
        a, b = T.copy(), T.copy()
        a[:3, 3] += self.half_width * z
        b[:3, 3] -= self.half_width * z
        return a, b


def body_of(robot, node: int) -> int:
    """The rigid body a node rides on: itself when its joint moves (or the base), else its
    antecedent's body."""
    while node != 0:
        n = robot.node(node)
        if getattr(n, "movable", False):
            return node
        node = n.pred
    return 0


def _inv(T: np.ndarray) -> np.ndarray:
    out = np.eye(4)
    R = T[:3, :3]
    out[:3, :3] = R.T
    out[:3, 3] = -R.T @ T[:3, 3]
    return out


def plate_mesh(points: np.ndarray, thickness: float, margin: float = 0.0,
               sections: int = 16) -> tuple[trimesh.Trimesh, np.ndarray | None] | None:
    """(convex hull mesh, unit normal or None) through `points` (k, 3); None when they are
    collinear or fewer than three. Coplanar points give a slab of `thickness` centred on their
    plane: its vertices are the points shifted by ±thickness/2 along the normal; with a
    `margin` > 0 the outline is rounded `margin` beyond each point (a circle of `sections`
    vertices around each, in the plane), so the plate shows past the joints drawn there."""
    P = np.unique(np.round(np.asarray(points, dtype=float), 12), axis=0)
    if len(P) < 3:
        return None
    c = P.mean(axis=0)
    _, s, vt = np.linalg.svd(P - c)
    size = float(s[0]) or 1.0
    if s[1] <= 1e-6 * size:
        return None  # collinear
    normal = vt[2] / np.linalg.norm(vt[2])
    if len(s) < 3 or s[2] <= 1e-6 * size:
        h = 0.5 * float(thickness) * normal
        if margin > 0:
            u, w = vt[0] / np.linalg.norm(vt[0]), np.cross(normal, vt[0] / np.linalg.norm(vt[0]))
            a = np.linspace(0.0, 2 * np.pi, int(sections), endpoint=False)
            ring = margin * (np.cos(a)[:, None] * u + np.sin(a)[:, None] * w)
            P = (P[:, None, :] + ring[None, :, :]).reshape(-1, 3)
        hull = trimesh.convex.convex_hull(np.vstack([P + h, P - h]))
        return hull, normal
    return trimesh.convex.convex_hull(P), None


def _platform_color(robot, body: int) -> tuple[int, int, int]:
    for fid in sorted(robot.frames):
        if body_of(robot, fid) == body and robot.frames[fid].color is not None:
            return tuple(robot.frames[fid].color)
    return PLATE_COLOR


def robot_plates(robot, kin, thickness: float, margin: float = 0.0) -> list[Plate]:
    """The platform and base plates of `robot` (see the module docstring), meshes in their
    node's frame, from the kinematics' poses at home."""
    if not robot.loops:
        return []
    return robot_plates_at(robot, kin.forward(np.asarray(kin.home(), dtype=float)), thickness, margin)


def robot_plates_at(robot, poses: dict, thickness: float, margin: float = 0.0) -> list[Plate]:
    """`robot_plates` from given link poses {node: base_T_node} (a pose where the loops are
    closed, e.g. the engine's at build time)."""
    if not robot.loops:
        return []
    on_body: dict[int, list[int]] = {}
    for lc in robot.loops:
        for n in (lc.a, lc.b):
            on_body.setdefault(body_of(robot, n), [])
            if n not in on_body[body_of(robot, n)]:
                on_body[body_of(robot, n)].append(n)
    plates: list[Plate] = []
    for body, nodes in sorted(on_body.items()):
        loops_here = sum(1 for lc in robot.loops if body in (body_of(robot, lc.a), body_of(robot, lc.b)))
        if body == 0 or loops_here < 2:
            continue
        nodes = ([body] if body not in nodes else []) + nodes
        inv = _inv(np.asarray(poses[body], dtype=float))
        pts = np.array([(inv @ np.asarray(poses[n], dtype=float))[:3, 3] for n in nodes])
        made = plate_mesh(pts, thickness, margin)
        if made is None:
            continue
        plates.append(Plate(body, "platform", made[0], pts, nodes, float(margin), made[1], float(thickness),
                            _platform_color(robot, body)))
    legs = [c for c in robot.children(0) if c in robot.links and robot.links[c].movable]
    if len(legs) >= 3:
        pts = np.array([np.asarray(poses[n], dtype=float)[:3, 3] for n in legs])
        made = plate_mesh(pts, thickness, margin)
        if made is not None:
            color = tuple(robot.base.color) if robot.base.color is not None else meshes.BASE_COLOR
            plates.append(Plate(0, "base", made[0], pts, legs, float(margin), made[1], float(thickness), color))
    return plates


def _near(x: float, v: float, tol: float) -> bool:
    return abs(float(x) - v) <= tol


def parallelograms(robot, radius: float, width: float = PARALLELOGRAM_WIDTH) -> list[Parallelogram]:
    """The Tsai-equivalent forearms of `robot` (module docstring) as parallelogram bars of
    capsule `radius`, `width` x forearm length apart."""
    if not robot.loops:
        return []
    out = []
    links = robot.links
    half = np.pi / 2
    for j2, l2 in sorted(links.items()):
        l1 = links.get(l2.pred)
        if l1 is None or l1.joint != "revolute" or l2.joint != "revolute":
            continue
        pred1 = links.get(l1.pred)
        if pred1 is None or pred1.joint != "revolute" or not _near(l1.alpha, 0.0, _ANGLE_TOL):
            continue
        if not (_near(abs(l2.alpha), half, _ANGLE_TOL) and _near(l2.d, 0.0, _LEN_TOL)
                and _near(l2.epsilon, 0.0, _LEN_TOL) and _near(l2.gamma, 0.0, _ANGLE_TOL)):
            continue
        kids = [c for c in robot.children(j2) if c in links]
        if len(kids) != 1:
            continue
        l3 = links[kids[0]]
        if l3.joint != "revolute" or not _near(l3.alpha, 0.0, _ANGLE_TOL) or not l3.d > _LEN_TOL:
            continue
        kids4 = [c for c in robot.children(l3.id) if c in links]
        if len(kids4) != 1:
            continue
        l4 = links[kids4[0]]
        if not (l4.joint == "revolute" and _near(l4.alpha, -l2.alpha, _ANGLE_TOL) and _near(l4.d, 0.0, _LEN_TOL)):
            continue
        end = meshes.child_segment_points(l3)[-1]
        length = float(np.linalg.norm(end))
        bar = meshes.capsule_between(np.zeros(3), end, radius)
        if bar is None:
            continue
        out.append(Parallelogram(node=j2, axis_node=l1.id, half_width=0.5 * width * length,
                                 length=length, mesh=bar))
    return out
