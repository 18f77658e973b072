"""URDF `<visual>` and `<collision>` records → model Visuals and covering CollisionShapes.

Visuals keep their origin, scale and colour (inline `<color>` or a robot-level `<material>`);
mesh URIs are resolved to files (a missing file is a warning naming file and link, and the
visual is left out so the link gets generated geometry).

Collision geometry becomes shapes that cover it: a sphere stays a sphere; a cylinder becomes
the capsule on its axis with its radius (covers it, overshooting each end by the radius); a
box or a mesh becomes the capsule along the principal axis of its corners / vertices (the axis
of largest spread), the segment spanning their projections on that axis and the radius their
largest distance from it, so every corner / vertex is inside. A mesh that cannot be read
gives no shape (with a warning).
"""

from __future__ import annotations

import re
from functools import lru_cache
from pathlib import Path

import numpy as np

from ..model import CollisionShape, Visual
from ..rotations import rpy_to_matrix
from .expand import locate_text
from .packages import resolve_uri
from .reading import UrdfGeometry, UrdfModel

__all__ = ["convert_visuals", "convert_collisions", "covering_capsule"]


def _rgb(rgba) -> tuple[tuple[int, int, int] | None, float]:
    if rgba is None:
        return None, 1.0
    return tuple(int(round(255 * float(c))) for c in rgba[:3]), float(rgba[3])  # type: ignore[return-value]


def _where(model: UrdfModel, g: UrdfGeometry) -> str:
    """file:line of a geometry's URI: in the xacro source that spells it out when there is one
    (else the line of the expanded text), in the URDF file otherwise."""
    if model.xacro_files and g.filename:
        found = locate_text(model.xacro_files, re.escape(g.filename))
        if found is not None:
            return f"{found[0]}:{found[1]}:{found[2]}"
    return f"{model.source}:{g.line}"


def _mesh_path(model: UrdfModel, g: UrdfGeometry, link: str, what: str, warnings: list[str]) -> Path | None:
    path, why = resolve_uri(g.filename or "", model.folder)
    if path is None:
        warnings.append(f"{_where(model, g)}: warning: link {link!r}: {what} mesh {g.filename!r} "
                        f"cannot be resolved: {why}")
        return None
    if not path.is_file():
        warnings.append(f"{_where(model, g)}: warning: link {link!r}: {what} mesh file not found: {path}"
                        + (" (generated geometry instead)" if what == "visual" else ""))
        return None
    return path


def convert_visuals(model: UrdfModel, link: str, warnings: list[str]) -> list[Visual]:
    out = []
    for g in model.links[link].visuals:
        rgba = g.rgba
        if rgba is None and g.material is not None:
            rgba = model.materials.get(g.material)
        color, opacity = _rgb(rgba)
        v = Visual(kind=g.kind if g.kind != "capsule" else "cylinder", size=tuple(g.size), xyz=tuple(g.xyz),
                   rpy=tuple(g.rpy), scale=tuple(g.scale), color=color, opacity=opacity)
        if g.kind == "mesh":
            path = _mesh_path(model, g, link, "visual", warnings)
            if path is None:
                continue
            v.filename = path
        out.append(v)
    return out


@lru_cache(maxsize=128)
def _mesh_vertices(path: Path) -> np.ndarray | None:
    import trimesh

    try:
        mesh = trimesh.load(str(path), force="mesh")
        v = np.asarray(mesh.vertices, dtype=float)
    except Exception:  # any unreadable file: no collision shape, a warning from the caller
        return None
    return v if len(v) else None


def covering_capsule(points: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """(p1, p2, radius) of a capsule along the points' principal axis that contains every point."""
    pts = np.asarray(points, dtype=float)
    c = pts.mean(axis=0)
    _, _, vt = np.linalg.svd(pts - c, full_matrices=False)
    a = vt[0]
    t = (pts - c) @ a
    perp = (pts - c) - np.outer(t, a)
    radius = float(np.sqrt((perp ** 2).sum(axis=1)).max())
    return c + t.min() * a, c + t.max() * a, radius


def convert_collisions(model: UrdfModel, link: str, warnings: list[str]) -> list[CollisionShape]:
    out = []
    for g in model.links[link].collisions:
        R = rpy_to_matrix(g.rpy)
        o = np.asarray(g.xyz, dtype=float)
        if g.kind == "sphere":
            out.append(CollisionShape("sphere", p1=tuple(o), p2=tuple(o), radius=float(g.size[0]), line=g.line))
            continue
        if g.kind in ("cylinder", "capsule"):
            r, length = g.size
            half = R @ np.array([0.0, 0.0, length / 2.0])
            out.append(CollisionShape("capsule", p1=tuple(o - half), p2=tuple(o + half), radius=float(r),
                                      line=g.line))
            continue
        if g.kind == "box":
            h = np.asarray(g.size, dtype=float) / 2.0
            pts = np.array([[sx * h[0], sy * h[1], sz * h[2]] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
        else:  # mesh
            path = _mesh_path(model, g, link, "collision", warnings)
            if path is None:
                continue
            verts = _mesh_vertices(path)
            if verts is None:
                warnings.append(f"{model.source}:{g.line}: warning: link {link!r}: collision mesh {path} "
                                "cannot be read; no collision shape")
                continue
            pts = verts * np.asarray(g.scale, dtype=float)
        pts = pts @ R.T + o
        p1, p2, radius = covering_capsule(pts)
        out.append(CollisionShape("capsule", p1=tuple(map(float, p1)), p2=tuple(map(float, p2)),
                                  radius=radius, line=g.line))
    return out
