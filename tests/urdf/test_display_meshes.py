"""Every example-robot-data mesh the app decimates for display stays whole, and a textured one keeps
its texture.

Truths: trimesh's own area of the file as loaded (`trimesh.load(..., force="mesh")`: every part,
with its scene placement); trimesh's closest point on the original surface and the UV there
(barycentric in the original triangle). The budget is the app's rule (`display_budget` of the
robot's mesh visuals), each file at the smallest budget of the robots that use it. Under CI=true a
missing example-robot-data fails (conftest.need_robots)."""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

import numpy as np
import trimesh
from lxml import etree

from cinegen_app import load_robot
from cinegen_app.model import Visual
from cinegen_app.geometry import visuals as V
from cinegen_app.scene.drawing.robot_view import display_budget
from cinegen_app.urdf.packages import resolve_uri

from .conftest import need_robots

MESH_SUFFIXES = (".dae", ".stl", ".obj")


def _mesh_visuals(urdf: Path) -> list[Path]:
    """The existing mesh files of a URDF's <visual>s, as the app counts them: from the loaded robot,
    or (a file the reader refuses today) from the XML with the app's URI resolution."""
    try:
        doc = load_robot(urdf)
    except Exception:
        files = []
        for m in etree.parse(str(urdf)).getroot().iterfind("link/visual/geometry/mesh"):
            path, _ = resolve_uri(m.get("filename", ""), urdf.parent)
            if path is not None and path.is_file():
                files.append(path)
        return files
    return [Path(v.filename) for r in doc.robots.values()
            for n in [r.node(0)] + [r.node(i) for i in sorted(list(r.links) + list(r.frames))]
            for v in n.visuals if v.kind == "mesh"]


@lru_cache(maxsize=1)
def _budgets() -> dict[Path, int]:
    """Each mesh file used by an example-robot-data URDF -> the smallest per-file budget it gets."""
    out: dict[Path, int] = {}
    for urdf in sorted(need_robots().rglob("*.urdf")):
        files = _mesh_visuals(urdf)
        for f in files:
            if f.suffix.lower() in MESH_SUFFIXES:
                out[f] = min(out.get(f, 1 << 30), display_budget(len(files)))
    return out


def test_the_budget_counts_what_the_loader_gives():
    """The XML count used for files the reader refuses is the loader's count where it loads."""
    root = need_robots()
    urdf = root / "baxter_description/urdf/baxter.urdf"
    doc = load_robot(urdf)
    robot = next(iter(doc.robots.values()))
    loaded = sum(v.kind == "mesh" for n in [robot.node(0)] + [robot.node(i) for i in list(robot.links) + list(robot.frames)]
                 for v in n.visuals)
    xml = [m for m in etree.parse(str(urdf)).getroot().iterfind("link/visual/geometry/mesh")
           if (p := resolve_uri(m.get("filename", ""), urdf.parent)[0]) is not None and p.is_file()]
    assert loaded == len(xml) == len(_mesh_visuals(urdf)) > 20


def test_every_decimated_example_robot_mesh_keeps_its_surface():
    budgets = _budgets()
    decimated, torn = [], []
    for path, budget in sorted(budgets.items()):
        parts = V.visual_parts(Visual(kind="mesh", filename=path), budget)
        if not parts:
            continue  # no triangles trimesh can read (ANYmal B's foot): generated geometry instead
        if all(len(p.mesh.faces) == len(p.original.faces) for p in parts):
            continue  # within the budget: shown as it is
        decimated.append(path)
        area = trimesh.load(str(path), force="mesh").area
        kept = sum(p.mesh.area for p in parts) / area
        if kept < 0.9:
            torn.append(f"{path.relative_to(need_robots())}: {kept:.1%} of its area at {budget} triangles")
    assert len(decimated) >= 50, f"only {len(decimated)} meshes decimated: the survey lost its files"
    assert not torn, "\n".join(torn)


def _uv_on_original(original: trimesh.Trimesh, points: np.ndarray) -> np.ndarray:
    """The original's UV at the closest point of its surface to each point."""
    closest, _, tri = trimesh.proximity.closest_point(original, points)
    bary = trimesh.triangles.points_to_barycentric(original.triangles[tri], closest)
    uv = np.asarray(original.visual.uv)[np.asarray(original.faces)[tri]]  # (n, 3, 2)
    return np.einsum("nk,nkj->nj", bary, uv)


def test_a_decimated_textured_mesh_keeps_its_image_and_uvs():
    """ANYmal C's top shell (9,543 triangles, a 2048-pixel texture) is decimated to its budget in
    the ANYmal C (45 mesh files): its display copy has a TextureVisuals with an image and one UV
    per vertex, and the UV at the centre of each display triangle (the mean of its corners') is the
    original's UV where that centre lies on the original surface (closest point), within what a
    vertex moves (centres, not vertices: a vertex on a seam has a UV in each chart)."""
    path = need_robots() / "anymal_c_simple_description/meshes/top_shell.dae"
    budget = _budgets()[path]
    (part,) = V.visual_parts(Visual(kind="mesh", filename=path), budget)
    disp, orig = part.mesh, part.original
    assert len(disp.faces) < len(orig.faces)
    assert isinstance(disp.visual, trimesh.visual.TextureVisuals) and part.textured
    img = disp.visual.material.baseColorTexture
    assert img is not None and max(img.size) <= 512
    assert disp.visual.uv.shape == (len(disp.vertices), 2)
    uv = np.asarray(disp.visual.uv)[np.asarray(disp.faces)].mean(axis=1)
    err = np.linalg.norm(uv - _uv_on_original(orig, disp.triangles_center), axis=1)
    assert np.median(err) < 2e-3 and np.percentile(err, 99) < 0.03 and err.max() < 0.1
