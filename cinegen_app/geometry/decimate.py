"""Display copies of big meshes: welded, decimated, checked whole, with their texture or colours.

    copy = display_copy(mesh, faces)   # within about `faces` triangles; the mesh itself when smaller
    copies = display_copies(parts, budget)   # the parts of one file sharing a budget
    textured(copy)                     # True when it carries a texture image with UVs or vertex colours

Quadric decimation (fast-simplification, trimesh's backend) collapses edges between vertices
it knows are shared. Many files (COLLADA above all) give one vertex per triangle corner, so
to the decimator every triangle is an island: whole regions collapse and the robot looks torn.
So, in this order:

1. Weld (`trimesh`'s `merge_vertices`): coincident vertices become one, whatever their normals.
   A mesh with a texture image keeps a vertex per (position, UV): its UV seams stay split, so
   every vertex has one well-defined UV.
2. Decimate with fast-simplification at the target face count, asking for the collapse
   history (`return_collapses=True`); `replay_simplification` turns it into the map from the
   welded vertices to the kept ones. Each kept vertex takes the UV (or vertex colour) of the
   welded vertex that survived the collapses: the texture follows the geometry. A textured
   mesh is decimated with `preserve_border=True`, so the vertices on its seams (borders of the
   split mesh) never move and the two sides of a seam stay sealed. Face colours become vertex
   colours first.
3. Keep the result only if its surface area is within AREA_RANGE of the original (a torn or
   collapsed copy loses area; a bloated one gains). Otherwise try again with the border kept
   (open meshes lose area at their borders), then at RETRY times more faces, and show the
   original when nothing smaller passes. The parts of one file share its budget: what a part
   needs beyond its share is taken back from parts that can be decimated further and stay whole.

Textures of a display copy are at most TEXTURE_PIXELS on a side (the browser receives every
mesh with its image). Chosen over carrying UVs by projection onto the original (which smears
across seams) and over welding positions only (a seam vertex then has several UVs).
"""

from __future__ import annotations

import logging

import numpy as np
import trimesh

log = logging.getLogger(__name__)

__all__ = ["display_copy", "display_copies", "decimate", "weld", "textured", "AREA_RANGE", "RETRY", "TEXTURE_PIXELS"]

#: A decimated copy is kept when its area / the original's area lies in this range.
AREA_RANGE = (0.90, 1.10)
#: Factor on the face count between two attempts.
RETRY = 1.5
#: Longest side (pixels) of a display copy's texture image.
TEXTURE_PIXELS = 512

_warned = False  # the 'cannot simplify' warning is logged once


def _image(mesh: trimesh.Trimesh):
    """The texture image of a mesh with per-vertex UVs, else None."""
    vis = mesh.visual
    if getattr(vis, "kind", None) != "texture" or getattr(vis, "uv", None) is None:
        return None
    if len(vis.uv) != len(mesh.vertices):
        return None
    mat = vis.material
    return getattr(mat, "baseColorTexture", None) or getattr(mat, "image", None)


def _vertex_colored(mesh: trimesh.Trimesh) -> bool:
    vis = mesh.visual
    if getattr(vis, "kind", None) not in ("vertex", "face"):
        return False
    cols = vis.vertex_colors if vis.kind == "vertex" else vis.face_colors
    return len(np.unique(np.asarray(cols), axis=0)) > 1


def textured(mesh: trimesh.Trimesh) -> bool:
    """True when the mesh carries a texture image with UVs, or colours that vary over it."""
    try:
        return _image(mesh) is not None or _vertex_colored(mesh)
    except Exception:  # an odd visual is cosmetic: draw the mesh in one colour
        return False


def weld(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    """A copy with coincident vertices merged (normals ignored; UVs kept apart when textured)."""
    out = mesh.copy()
    if out.visual.kind == "face" and _vertex_colored(out):
        out.visual = trimesh.visual.ColorVisuals(out, vertex_colors=out.visual.vertex_colors)
    out.merge_vertices(merge_tex=_image(out) is None, merge_norm=True)
    return out


def _survivors(welded: trimesh.Trimesh, faces: np.ndarray, collapses: np.ndarray, n_out: int) -> np.ndarray:
    """For each vertex of the decimated mesh, the welded vertex it is (the one the collapses kept)."""
    import fast_simplification

    _, replay_faces, mapping = fast_simplification.replay_simplification(
        np.asarray(welded.vertices, dtype=np.float64), np.asarray(welded.faces), collapses)
    if replay_faces.shape != faces.shape or not np.array_equal(replay_faces, faces):
        raise ValueError("the replayed decimation differs from the decimation")
    mapping = np.asarray(mapping)
    src = np.arange(len(mapping))
    out = np.full(n_out, -1, dtype=np.int64)
    ok = (mapping >= 0) & (mapping < n_out)
    out[mapping[ok]] = src[ok]  # any welded vertex that went into it...
    kept = ok.copy()
    if len(collapses):
        kept[np.asarray(collapses)[:, 1]] = False
    out[mapping[kept]] = src[kept]  # ...and the one that survived, when there is one
    if (out < 0).any():
        raise ValueError("a decimated vertex comes from no vertex")
    return out


def decimate(welded: trimesh.Trimesh, faces: int, keep_border: bool) -> trimesh.Trimesh:
    """`welded` quadric-decimated to about `faces` triangles, its UVs or vertex colours carried."""
    import fast_simplification

    v, f, collapses = fast_simplification.simplify(
        np.asarray(welded.vertices, dtype=np.float64), np.asarray(welded.faces),
        target_count=int(faces), preserve_border=bool(keep_border), return_collapses=True)
    out = trimesh.Trimesh(vertices=v, faces=f, process=False)
    vis = welded.visual
    if _image(welded) is not None:
        src = _survivors(welded, f, collapses, len(v))
        out.visual = trimesh.visual.TextureVisuals(uv=np.asarray(vis.uv)[src], material=vis.material)
    elif getattr(vis, "kind", None) == "vertex":
        src = _survivors(welded, f, collapses, len(v))
        out.visual = trimesh.visual.ColorVisuals(out, vertex_colors=np.asarray(vis.vertex_colors)[src])
    elif getattr(vis, "kind", None) == "texture":  # a material without image (COLLADA colours)
        out.visual = trimesh.visual.TextureVisuals(material=vis.material)
    return out


def _whole(copy: trimesh.Trimesh, area: float) -> bool:
    lo, hi = AREA_RANGE
    return len(copy.faces) > 0 and lo * area <= float(copy.area) <= hi * area


def _small_texture(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    """The mesh with its texture image at most TEXTURE_PIXELS on a side (a copy when resized)."""
    img = _image(mesh)
    if img is None or max(img.size) <= TEXTURE_PIXELS:
        return mesh
    k = TEXTURE_PIXELS / max(img.size)
    small = img.resize((max(1, round(img.size[0] * k)), max(1, round(img.size[1] * k))))
    out = mesh.copy()
    mat = out.visual.material.copy()
    if getattr(mat, "baseColorTexture", None) is not None:
        mat.baseColorTexture = small
    else:
        mat.image = small
    out.visual = trimesh.visual.TextureVisuals(uv=np.asarray(out.visual.uv), material=mat)
    return out


def _whole_at(welded: trimesh.Trimesh, faces: int, area: float) -> trimesh.Trimesh | None:
    """The copy decimated to `faces` that keeps the area (border free, then kept), else None."""
    seams = _image(welded) is not None  # textured: seams are borders that must not move
    for keep_border in ((True,) if seams else (False, True)):
        copy = decimate(welded, faces, keep_border)
        if _whole(copy, area):
            return copy
    return None


def _decimated(mesh: trimesh.Trimesh, faces: int) -> trimesh.Trimesh | None:
    """The welded, decimated copy with the fewest faces (from `faces` up, by RETRY) that keeps
    the area, else None."""
    area = float(mesh.area)
    welded = weld(mesh)
    target = faces
    while target < len(welded.faces):
        copy = _whole_at(welded, target, area)
        if copy is not None:
            return copy
        target = int(np.ceil(target * RETRY))
    log.debug("no decimated copy keeps the area of a %d-face mesh: shown whole", len(mesh.faces))
    return None


def _unavailable(e: Exception) -> None:
    global _warned
    if not _warned:
        log.warning("cannot simplify meshes (%s): showing them whole", e)
        _warned = True


def display_copy(mesh: trimesh.Trimesh, faces: int) -> trimesh.Trimesh:
    """The mesh to draw: itself when it has at most `faces` triangles, else the welded, decimated
    copy with the fewest faces (from `faces` up, by RETRY) that keeps its area (AREA_RANGE),
    else the mesh itself. Textures at most TEXTURE_PIXELS."""
    faces = max(int(faces), 4)
    if len(mesh.faces) > faces:
        try:
            copy = _decimated(mesh, faces)
            if copy is not None:
                return _small_texture(copy)
        except Exception as e:  # no fast_simplification, or a degenerate mesh: show it whole
            _unavailable(e)
    return _small_texture(mesh)


def display_copies(meshes: list[trimesh.Trimesh], budget: int) -> list[trimesh.Trimesh]:
    """Display copies of the parts of one file sharing `budget` triangles: each part its share
    (in proportion to its faces, at least 64); the faces a part needs beyond its share to stay
    whole are then taken back, where they can be, from the parts that reached theirs (the
    biggest first, each decimated further only while it stays whole)."""
    total = sum(len(m.faces) for m in meshes) or 1
    shares = [max(int(budget * len(m.faces) / total), 64) for m in meshes]
    copies = [display_copy(m, n) for m, n in zip(meshes, shares)]
    over = sum(len(c.faces) for c in copies) - sum(shares)
    donors = sorted((i for i, m in enumerate(meshes) if len(m.faces) > shares[i] >= len(copies[i].faces)),
                    key=lambda i: -len(copies[i].faces))
    for i in donors:
        n = len(copies[i].faces)
        if over <= 0 or n <= 128:
            break
        try:
            copy = _whole_at(weld(meshes[i]), max(64, n - over, n // 2), float(meshes[i].area))
        except Exception as e:
            _unavailable(e)
            break
        if copy is not None and len(copy.faces) < n:
            over -= n - len(copy.faces)
            copies[i] = _small_texture(copy)
    return copies
