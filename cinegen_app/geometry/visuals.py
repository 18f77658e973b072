"""Model `Visual`s (URDF meshes and primitives) → display-ready trimesh parts in the node frame.

    parts = visual_parts(visual)            # [VisualPart], empty when the file cannot be read
    parts = node_parts(node)                # every Visual of a node
    part.mesh      # display mesh (node frame, metres), at most the triangle budget
    part.original  # the full-resolution mesh, same placement (for anything that needs it)
    part.color     # RGB 0-255 (the URDF material, else the file's own, else None: caller's palette)
    part.opacity
    part.textured  # the display mesh carries its file's texture image or colours (draw it as GLB)

Mesh files (STL, OBJ, PLY, GLB/glTF, COLLADA .dae through pycollada, OFF...) are read by
trimesh, each part of a multi-part file (DAE scene nodes) kept with its own colour. Parts
above the budget are simplified for display (decimate.py: welded, then quadric decimation by the
`fast_simplification` package, kept only when it keeps the surface area, UVs and vertex colours
carried); without that package the full mesh is shown (logged once). Files are read once per
(path, mtime).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np
import trimesh

from ..model import Visual
from ..rotations import rpy_to_matrix
from .decimate import display_copies, display_copy, textured

log = logging.getLogger(__name__)

__all__ = ["VisualPart", "visual_parts", "node_parts", "visual_transform", "DISPLAY_TRIANGLES"]

#: Triangles one visual may show; bigger meshes are decimated for the browser.
DISPLAY_TRIANGLES = 20_000


@dataclass
class VisualPart:
    mesh: trimesh.Trimesh
    original: trimesh.Trimesh
    color: tuple[int, int, int] | None
    opacity: float = 1.0
    textured: bool = False  # mesh has a texture image with UVs or its own vertex colours, no URDF colour


def visual_transform(v: Visual) -> np.ndarray:
    """node_T_visual of a Visual's origin (xyz m, rpy rad)."""
    T = np.eye(4)
    T[:3, :3] = rpy_to_matrix(v.rpy)
    T[:3, 3] = v.xyz
    return T


def _own_color(mesh: trimesh.Trimesh) -> tuple[int, int, int] | None:
    vis = mesh.visual
    try:
        mat = getattr(vis, "material", None)
        if mat is not None:
            c = getattr(mat, "baseColorFactor", None)
            if c is None:
                c = getattr(mat, "main_color", None)
            if c is not None:
                return tuple(int(x) for x in np.asarray(c)[:3])  # type: ignore[return-value]
        if vis.kind == "face":
            return tuple(int(x) for x in np.asarray(vis.face_colors)[:, :3].mean(axis=0))  # type: ignore
        if vis.kind == "vertex":
            return tuple(int(x) for x in np.asarray(vis.vertex_colors)[:, :3].mean(axis=0))  # type: ignore
    except Exception:  # colour is cosmetic: an odd material never stops a mesh from showing
        return None
    return None


@lru_cache(maxsize=256)
def _read_parts(path: str, mtime: float) -> tuple[tuple[trimesh.Trimesh, tuple | None], ...]:
    """(mesh in file units with its scene placement applied, own colour) per part of a file."""
    if path.lower().endswith(".nff"):
        from .meshes import read_nff
        mesh = read_nff(Path(path).read_text(encoding="utf-8", errors="replace"), path)
        return ((mesh, None),)
    loaded = trimesh.load(path, force="scene")
    out = []
    for node in loaded.graph.nodes_geometry:
        T, geom = loaded.graph[node]
        g = loaded.geometry[geom]
        if not isinstance(g, trimesh.Trimesh) or len(g.faces) == 0:
            continue
        m = g.copy()
        m.apply_transform(T)
        out.append((m, _own_color(g)))
    return tuple(out)


def _simplify(mesh: trimesh.Trimesh, faces: int) -> trimesh.Trimesh:
    """The display copy of one part (decimate.py: welded, decimated, area-checked, texture kept)."""
    return display_copy(mesh, faces)


@lru_cache(maxsize=256)
def _display_parts(path: str, mtime: float, budget: int):
    """(original, display, own colour) per part of a file, in file units; display within the budget."""
    parts = _read_parts(path, mtime)
    copies = display_copies([m for m, _ in parts], budget)
    return tuple((m, d, own) for (m, own), d in zip(parts, copies))


def _primitive(v: Visual) -> trimesh.Trimesh:
    if v.kind == "box":
        return trimesh.creation.box(extents=v.size)
    if v.kind == "cylinder":
        return trimesh.creation.cylinder(radius=v.size[0], height=v.size[1], sections=32)
    return trimesh.creation.icosphere(subdivisions=3, radius=v.size[0])


def visual_parts(v: Visual, budget: int = DISPLAY_TRIANGLES) -> list[VisualPart]:
    """The display parts of one Visual in its node's frame; [] (logged) when its file cannot be read."""
    T = visual_transform(v)
    color = tuple(int(c) for c in v.color) if v.color is not None else None
    if v.kind != "mesh":
        m = _primitive(v)
        m.apply_transform(T)
        return [VisualPart(m, m, color, float(v.opacity))]
    path = Path(v.filename) if v.filename is not None else None
    try:
        parts = _display_parts(str(path), path.stat().st_mtime, int(budget))  # type: ignore[union-attr]
    except Exception as e:  # unreadable or missing file: the caller draws generated geometry
        log.warning("cannot read mesh %s: %s", path, e)
        return []
    S = np.diag([*map(float, v.scale), 1.0])
    out = []
    for orig, disp, own in parts:
        placed = []
        for m in (orig, disp):
            m = m.copy()
            m.apply_transform(T @ S)
            if np.linalg.det(S[:3, :3]) < 0:  # a mirroring scale flips the winding
                m.invert()
            placed.append(m)
        out.append(VisualPart(placed[1], placed[0], color if color is not None else own, float(v.opacity),
                              textured=color is None and textured(placed[1])))
    return out


def node_parts(node, budget: int = DISPLAY_TRIANGLES) -> list[VisualPart]:
    """All display parts of a node's Visuals (base, link or frame), in the node's frame; [] when it
    has none that can be read (the caller then draws generated geometry)."""
    out: list[VisualPart] = []
    for v in getattr(node, "visuals", ()):
        out.extend(visual_parts(v, budget))
    return out
