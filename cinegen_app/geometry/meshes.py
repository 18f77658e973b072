"""Link geometry: graphics files (trimesh, NFF through nff.py) and generated Kleinfinger geometry.

No viser here: everything returns `trimesh.Trimesh` objects in the node's own frame, in
metres; the scene puts them under the node's scene node.

Graphics files: STL, OBJ, PLY, GLB/GLTF, OFF... through trimesh; NFF (the paper's format)
through nff.py's reader (also registered with trimesh).

Generated geometry (a link without a file) shows the Kleinfinger structure of

    pred_T_node = Rz(gamma) Tz(epsilon) Rx(alpha) Tx(d) Rz(theta) Tz(r):

a revolute joint is a cylinder along the node's z axis at the joint (z = -r in the node
frame), a prismatic joint a box, the body of a node carries capsules from its origin along
z by epsilon_c then along the common normal by d_c to each child c's joint, a fixed frame is
a small set of axes.
"""

from __future__ import annotations

import colorsys
import logging
from pathlib import Path
from typing import Iterable

import numpy as np
import trimesh

from ..kinematics.transforms import kk_transform
from ..rotations import look_at
from .nff import NFFError, read_nff  # noqa: F401 (NFFError: part of load_mesh's contract)

log = logging.getLogger(__name__)

#: Per-link colours when the file gives none (RGB 0-255), cycled by link order.
PALETTE: tuple[tuple[int, int, int], ...] = (
    (231, 111, 81), (42, 157, 143), (233, 196, 106), (69, 123, 157), (244, 162, 97),
    (131, 56, 236), (58, 134, 255), (255, 0, 110), (138, 201, 38), (255, 190, 11),
)
BASE_COLOR = (110, 115, 125)
JOINT_COLOR = (55, 60, 70)
WARNING_COLOR = (255, 140, 0)
ERROR_COLOR = (220, 30, 30)

MESH_SUFFIXES = (".stl", ".obj", ".ply", ".glb", ".gltf", ".off", ".dae", ".3mf", ".nff")


def link_color(index: int, color: tuple[int, int, int] | None = None) -> tuple[int, int, int]:
    """The model colour if given, else the palette entry for this link index."""
    if color is not None:
        return tuple(int(c) for c in color)  # type: ignore[return-value]
    return PALETTE[index % len(PALETTE)]


def darker(color: Iterable[int], factor: float = 0.6) -> tuple[int, int, int]:
    r, g, b = (c / 255.0 for c in color)
    h, l, s = colorsys.rgb_to_hls(r, g, b)
    r, g, b = colorsys.hls_to_rgb(h, l * factor, s)
    return (int(r * 255), int(g * 255), int(b * 255))


# -- primitives ------------------------------------------------------------------------------

def capsule_between(p0, p1, radius: float, sections: int = 20) -> trimesh.Trimesh | None:
    """A capsule whose sphere centres are p0 and p1 (None when they coincide)."""
    p0, p1 = np.asarray(p0, dtype=float), np.asarray(p1, dtype=float)
    v = p1 - p0
    length = float(np.linalg.norm(v))
    if length < 1e-9:
        return None
    m = trimesh.creation.capsule(height=length, radius=radius, count=[sections, sections])
    T = trimesh.geometry.align_vectors([0, 0, 1], v / length)
    T[:3, 3] = (p0 + p1) / 2.0
    m.apply_transform(T)
    return m


def cylinder_z(center_z: float, radius: float, height: float, sections: int = 28) -> trimesh.Trimesh:
    m = trimesh.creation.cylinder(radius=radius, height=height, sections=sections)
    m.apply_translation([0.0, 0.0, center_z])
    return m


def box_z(center_z: float, half_width: float, height: float) -> trimesh.Trimesh:
    m = trimesh.creation.box(extents=[2 * half_width, 2 * half_width, height])
    m.apply_translation([0.0, 0.0, center_z])
    return m


def concat(meshes: Iterable[trimesh.Trimesh | None]) -> trimesh.Trimesh | None:
    ms = [m for m in meshes if m is not None and len(m.faces)]
    if not ms:
        return None
    return trimesh.util.concatenate(ms) if len(ms) > 1 else ms[0]


# -- generated geometry ----------------------------------------------------------------------

def child_segment_points(child) -> list[np.ndarray]:
    """Points (in the pred frame) from the pred origin to the child's joint: O, then along
    z_pred by epsilon, then along the common normal by d."""
    g, e, dd = float(child.gamma), float(child.epsilon), float(child.d)
    p0 = np.zeros(3)
    p1 = np.array([0.0, 0.0, e])
    p2 = p1 + np.array([dd * np.cos(g), dd * np.sin(g), 0.0])
    return [p0, p1, p2]


def joint_axis_in_pred(child) -> np.ndarray:
    """The child's joint axis z_child expressed in the pred frame (theta does not matter)."""
    T = kk_transform(child.gamma, child.epsilon, child.alpha, child.d, 0.0, 0.0)
    return T[:3, 2]


def generated_geometry(robot, node_id: int, radius: float) -> dict[str, trimesh.Trimesh | None]:
    """Generated meshes of one node, in its own frame (m).

    Returns {"joint": joint cylinder/box or None, "body": capsules to the children (and
    along r) or None, "rail": prismatic rails of the children or None}.
    `radius` is the capsule radius; joints are a little wider.
    """
    node = robot.node(node_id)
    parts_body: list[trimesh.Trimesh | None] = []
    parts_rail: list[trimesh.Trimesh | None] = []
    joint = None
    kind = getattr(node, "joint", "fixed") if node_id != 0 else "base"
    if kind == "revolute":
        r = float(node.r)
        joint = cylinder_z(-r, 1.5 * radius, 3.2 * radius)
        parts_body.append(capsule_between([0, 0, -r], [0, 0, 0], radius))
    elif kind == "prismatic":
        joint = box_z(0.0, 1.4 * radius, 3.0 * radius)
        lo, hi = _stroke(node)
        if lo > 0.0:  # a telescopic leg (e.g. a hexapod's): the piston rod slides in the barrel
            rod = min(hi - lo, lo)
            if rod > 1e-6:
                parts_body.append(capsule_between([0, 0, -rod], [0, 0, 0], 0.6 * radius))
    elif kind == "base":
        joint = cylinder_z(-0.6 * radius, 4.0 * radius, 1.2 * radius, sections=40)
    else:  # a fixed link or a frame: a small sphere at the origin (axes are drawn by the scene)
        s = trimesh.creation.icosphere(subdivisions=2, radius=1.1 * radius)
        parts_body.append(s)
        r = float(getattr(node, "r", 0.0))
        if abs(r) > 1e-9:  # its own offset along z (e.g. a torso): nobody else draws it
            parts_body.append(capsule_between([0, 0, -r], [0, 0, 0], radius))

    for cid in robot.children(node_id):
        child = robot.node(cid)
        pts = child_segment_points(child)
        for a, b in zip(pts[:-1], pts[1:]):
            parts_body.append(capsule_between(a, b, radius))
        if getattr(child, "joint", "fixed") == "prismatic":
            # the rail of a prismatic child: along its axis over its stroke
            axis = joint_axis_in_pred(child)
            lo, hi = _stroke(child)
            if lo > 0.0:
                # the slider never comes back to the joint: draw a barrel from the joint to
                # the shortest length (the child carries the rod), so the leg looks connected
                parts_rail.append(capsule_between(pts[-1], pts[-1] + lo * axis, radius))
                continue
            if hi - lo < 2 * radius:
                lo, hi = lo - radius, hi + radius
            parts_rail.append(capsule_between(pts[-1] + lo * axis, pts[-1] + hi * axis, 0.6 * radius))
    return {"joint": joint, "body": concat(parts_body), "rail": concat(parts_rail)}


def _stroke(node) -> tuple[float, float]:
    """(lo, hi) travel of a prismatic node (m): its limits, else 0..r."""
    lim = getattr(node, "limits", None)
    if lim is not None and all(np.isfinite(lim)):
        return float(lim[0]), float(lim[1])
    r = float(getattr(node, "r", 0.0))
    return min(0.0, r), max(0.0, r)


def robot_extent(robot, poses: dict | None = None) -> float:
    """A characteristic size of the robot (m): the largest distance between node origins at
    `poses` (base_T_node), else the sum of the link offsets."""
    if poses:
        pts = np.array([np.asarray(T)[:3, 3] for T in poses.values()] + [np.zeros(3)])
        ext = float(np.max(np.linalg.norm(pts[:, None, :] - pts[None, :, :], axis=-1)))
    else:
        nodes = list(robot.links.values()) + list(robot.frames.values())
        ext = float(sum(abs(n.d) + abs(n.epsilon) + abs(n.r) for n in nodes))
    return ext if ext > 1e-6 else 0.1


def geometry_radius(extent: float) -> float:
    """Capsule radius for generated geometry, ~2.5 % of the robot's size."""
    return float(np.clip(0.025 * extent, 0.002, 0.06))


# -- graphics files --------------------------------------------------------------------------

def load_mesh(path: str | Path, scale: float = 0.001) -> trimesh.Trimesh:
    """Load a graphics file as one mesh, scaled to metres (scale = metres per file unit)."""
    path = Path(path)
    if path.suffix.lower() == ".nff":
        mesh = read_nff(path.read_text(errors="replace"), source=str(path))
    else:
        loaded = trimesh.load(str(path), force="mesh")
        if not isinstance(loaded, trimesh.Trimesh):
            raise ValueError(f"{path}: no mesh found")
        mesh = loaded
    if len(mesh.faces) == 0:
        raise ValueError(f"{path}: empty mesh")
    # NaN / inf vertices would make the scene's bounds, grid and initial camera NaN
    if not (np.isfinite(np.asarray(mesh.vertices, dtype=float)).all() and np.isfinite(float(scale))):
        raise ValueError(f"{path}: vertex coordinates or scale that are not finite numbers")
    mesh = mesh.copy()
    mesh.apply_scale(float(scale))
    return mesh


def has_own_colors(mesh: trimesh.Trimesh) -> bool:
    """True when the file carries colours or textures worth keeping (draw it as GLB)."""
    vis = mesh.visual
    if getattr(vis, "kind", None) == "texture":
        return True
    if getattr(vis, "kind", None) in ("face", "vertex"):
        try:
            cols = vis.face_colors if vis.kind == "face" else vis.vertex_colors
            return len(np.unique(np.asarray(cols)[:, :3], axis=0)) > 1 or getattr(vis, "defined", False)
        except Exception:
            return False
    return False


def transform_points(T: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Points (n, 3) of a node frame mapped by base_T_node (4x4)."""
    T = np.asarray(T, dtype=float)
    return np.asarray(pts, dtype=float) @ T[:3, :3].T + T[:3, 3]


def hull_points(pts: np.ndarray) -> np.ndarray:
    """The convex-hull vertices of a point set (the points themselves when degenerate)."""
    pts = np.asarray(pts, dtype=float).reshape(-1, 3)
    if len(pts) < 5:
        return pts
    try:
        from scipy.spatial import ConvexHull
        return pts[ConvexHull(pts).vertices]
    except Exception:  # flat or collinear geometry: fall back to the box corners
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        return np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])


def nice_step(x: float) -> float:
    """The number 1, 2 or 5 times a power of ten nearest above x (> 0)."""
    x = max(float(x), 1e-6)
    e = np.floor(np.log10(x))
    for m in (1.0, 2.0, 5.0, 10.0):
        if m * 10 ** e >= x * 0.999:
            return float(m * 10 ** e)
    return float(10 ** (e + 1))


def camera_for_bounds(lo, hi, fov: float = 75.0 * np.pi / 180.0, aspect: float = 1.5,
                      panel: float = 0.25, azimuth_deg: float = -55.0, elevation_deg: float = 25.0,
                      margin: float = 1.15, points=None) -> tuple[np.ndarray, np.ndarray]:
    """(position, look_at) of a camera that sees the box [lo, hi] (z up) whole from a 3/4
    view: from the -y side turned toward +x (azimuth measured from +x), slightly above.
    `points` (n, 3), when given, are fitted instead of the box corners (tighter).

    `aspect` is the window's width / height, `panel` the fraction of the width covered by
    the GUI panel on the right: the box is centred in the rest. With the view basis (right
    u, up v, back w) and the box corners c relative to the box centre, a corner is inside
    when |c.v| <= t (D - c.w) and |c.u| <= (1 - panel) aspect t (D - c.w), t = tan(fov/2);
    D is the smallest distance satisfying both for every corner, times `margin`. The look-at
    point is then shifted right by panel * aspect * t * D so the box centre projects to the
    middle of the uncovered part."""
    lo, hi = np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
    centre = (lo + hi) / 2.0
    az, el = np.radians(azimuth_deg), np.radians(elevation_deg)
    w = np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])  # centre -> camera
    u, v, _ = look_at(centre + w, centre).T  # the view basis: right, up (back = w)
    t = np.tan(fov / 2.0)
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    c = (corners if points is None else np.asarray(points, dtype=float).reshape(-1, 3)) - centre
    cu, cv, cw = c @ u, c @ v, c @ w
    D = float(np.max(np.maximum(cw + np.abs(cv) / t, cw + np.abs(cu) / ((1.0 - panel) * aspect * t))))
    D = max(D * margin, 1e-3 + float(np.max(cw)))
    look = centre + panel * aspect * t * D * u
    return look + D * w, look
