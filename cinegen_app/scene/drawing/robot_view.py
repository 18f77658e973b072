"""A robot's scene nodes: base, links and frames with their axes, graphics files and generated geometry.

A `RobotView` draws one robot under a root path; it knows nothing of engines or sensors:
poses come in as {node: base_T_node}. The live robot has one at `/robots/<robot>`; a
second, translucent copy (a measured-robot ghost) is another `RobotView` under
`/robots/<robot>/measured` with `opacity < 1` and no click callback.

    <root>                  frame (its position is the robot's placement for the live robot)
    <root>/base             the base (node 0), identity in the robot frame
    <root>/links/<id>       link or frame <id>: base_T_node (robot base frame)
        .../axes            its frame axes ("Show frames")
        .../mesh/<k>        graphics file k ("Show meshes")
        .../visual/<k>      part k of the node's model Visuals (URDF meshes and primitives, "Show meshes")
        .../geom/joint|body|rail|axes   generated Kleinfinger geometry ("Show generated geometry")
        .../geom/plate      the plate of a platform (of the base) several loops close on (plates.py)
    <root>/bars/<id>/0|1    a Delta forearm drawn as two parallelogram bars (link <id>'s body hidden)
"""

from __future__ import annotations

import logging
import re
from typing import Any, Callable

import numpy as np
import viser

from ...rotations import matrix_to_quat_wxyz
from ...geometry import meshes
from ...geometry import plates
from .. import viser_private as fastpose
from ..progress import progress
from .publisher import NodePoses
from ...geometry.visuals import DISPLAY_TRIANGLES, visual_parts

log = logging.getLogger(__name__)

#: Colour of a prismatic joint's rail.
RAIL_COLOR = (170, 175, 185)
#: Opacity of the warning halo around a graphics file with its own colours.
HALO_OPACITY = 0.45
#: Triangles a whole robot's mesh Visuals may show (shared among its mesh files, each at most
#: DISPLAY_TRIANGLES): a robot with many detailed meshes stays light in the browser.
ROBOT_TRIANGLES = 300_000


def display_budget(mesh_files: int) -> int:
    """Triangle budget of each of a robot's `mesh_files` mesh Visuals."""
    return max(2_000, min(DISPLAY_TRIANGLES, ROBOT_TRIANGLES // max(mesh_files, 1)))


def safe_name(name: str) -> str:
    """A robot name usable as one scene-tree path component."""
    s = re.sub(r"[^A-Za-z0-9_.-]+", "_", str(name)).strip("_")
    return s or "robot"


class RobotView:
    """The scene nodes of one robot under `root` (built by `build`, moved by `publish`)."""

    def __init__(self, server: viser.ViserServer, robot, root: str, radius: float,
                 position=(0.0, 0.0, 0.0), opacity: float = 1.0,
                 on_click: Callable[[int, int | None], None] | None = None, notes: list[str] | None = None):
        self.server = server
        self.robot = robot
        self.root = root
        self.radius = radius
        self.position = np.asarray(position, dtype=float)
        self.opacity = float(opacity)
        self.on_click = on_click  # called with (node id, client id) of a clicked link (None: not clickable)
        self.notes = notes if notes is not None else []  # user-facing load problems
        self.root_handle: Any = None
        self.node_handles: dict[int, Any] = {}
        self.axes: list[Any] = []
        self.mesh_nodes: dict[int, list[Any]] = {}
        self.geom_nodes: dict[int, list[Any]] = {}
        self.body_meshes: dict[int, tuple[Any, tuple[int, int, int]]] = {}
        # graphics-file meshes by node: (name, handle, its colour or None when the file has its
        # own colours, the mesh in the node frame); tinted / haloed with a warning colour
        self.file_meshes: dict[int, list[tuple[str, Any, Any, Any]]] = {}
        self.halos: dict[str, Any] = {}  # mesh name -> its warning halo (created on first use)
        self.bounds = (np.zeros(3), np.zeros(3))  # (lo, hi) of the drawn geometry at build, base frame
        self.hull = np.zeros((1, 3))  # convex-hull vertices of that geometry, base frame
        self.poses = NodePoses()  # what was last published of the link nodes
        self._pts: list[np.ndarray] = []
        self.bars: list[tuple[Any, list[Any]]] = []  # (plates.Parallelogram, its two bar handles)
        self._files = 0  # mesh files of the model Visuals, read so far (progress in the log)
        self._read = 0

    # -- building -------------------------------------------------------------------------
    def build(self, poses: dict[int, np.ndarray]) -> None:
        """Add the root frame and every node at `poses` (missing nodes at identity)."""
        sc = self.server.scene
        self.root_handle = sc.add_frame(self.root, show_axes=False,
                                        position=tuple(float(x) for x in self.position))
        sc.add_frame(f"{self.root}/links", show_axes=False)
        nodes = [0] + sorted(list(self.robot.links) + list(self.robot.frames))
        self._pts = []
        built = {nid: np.asarray(poses.get(nid, np.eye(4)), dtype=float) for nid in nodes}
        self._files = sum(1 for nid in nodes for v in getattr(self.robot.node(nid), "visuals", ())
                          if v.kind == "mesh")
        self._read = 0
        n_files = self._files + sum(len(getattr(self.robot.node(nid), "filenames", []) or []) for nid in nodes)
        with progress(self.server, f"Loading meshes of {self.robot.name}", total=n_files) as prog:
            done = 0
            for k, nid in enumerate(nodes):
                self._build_node(nid, k, built[nid])
                node = self.robot.node(nid)
                done += len(getattr(node, "filenames", []) or []) + sum(
                    1 for v in getattr(node, "visuals", ()) or () if v.kind == "mesh")
                prog.update(done, text=f"node {nid}")
        self._build_plates(built)
        pts = np.vstack(self._pts) if self._pts else np.zeros((1, 3))
        self.bounds = (pts.min(axis=0), pts.max(axis=0))
        self.hull = meshes.hull_points(pts)  # what the initial camera must see
        self._pts = []
        self.poses.track({nid: (self.node_name(nid), h) for nid, h in self.node_handles.items()}, built)

    def _build_plates(self, poses: dict[int, np.ndarray]) -> None:
        """Plates of the platforms and the base, Delta forearms as parallelograms (plates.py):
        a plate is generated geometry of its node; a forearm's body is hidden for its two bars."""
        sc = self.server.scene
        kw = {} if self.opacity >= 1.0 else {"opacity": self.opacity}
        for p in plates.robot_plates_at(self.robot, poses, thickness=1.2 * self.radius, margin=2.5 * self.radius):
            g = self._mesh(f"{self.node_name(p.node)}/geom/plate", p.mesh.vertices, p.mesh.faces, p.color, p.node)
            self.geom_nodes.setdefault(p.node, []).append(g)
        self.bars = []
        found = plates.parallelograms(self.robot, 0.7 * self.radius)
        if found:
            sc.add_frame(f"{self.root}/bars", show_axes=False)
        for b in found:
            body = self.body_meshes.get(b.node)
            if body is not None:
                body[0].visible = False  # the two bars replace the forearm
                self.geom_nodes[b.node] = [h for h in self.geom_nodes.get(b.node, []) if h is not body[0]]
            color = body[1] if body is not None else meshes.BASE_COLOR
            hs = []
            for k, T in enumerate(b.poses(poses)):
                hs.append(sc.add_mesh_simple(f"{self.root}/bars/{b.node}/{k}", b.mesh.vertices, b.mesh.faces,
                                             color=color, position=tuple(T[:3, 3]),
                                             wxyz=tuple(matrix_to_quat_wxyz(T[:3, :3])), **kw))
                self._clickable(hs[-1], b.node)
            self.geom_nodes.setdefault(b.node, []).extend(hs)
            self.bars.append((b, hs))

    def move_root(self, position) -> None:
        """Move the root frame (the live robot's placement)."""
        self.position = np.asarray(position, dtype=float)
        if self.root_handle is not None:
            self.root_handle.position = tuple(float(x) for x in self.position)

    def node_name(self, nid: int) -> str:
        return f"{self.root}/base" if nid == 0 else f"{self.root}/links/{nid}"

    def _mesh(self, name: str, vertices, faces, color, nid: int):
        kw = {} if self.opacity >= 1.0 else {"opacity": self.opacity}
        h = self.server.scene.add_mesh_simple(name, vertices, faces, color=color, **kw)
        self._clickable(h, nid)
        return h

    def _build_node(self, nid: int, index: int, pose: np.ndarray) -> None:
        sc = self.server.scene
        node = self.robot.node(nid)
        name = self.node_name(nid)
        h = sc.add_frame(name, show_axes=False, position=tuple(pose[:3, 3]),
                         wxyz=tuple(matrix_to_quat_wxyz(pose[:3, :3])))
        self.node_handles[nid] = h
        ax = sc.add_frame(f"{name}/axes", axes_length=2.5 * self.radius * 2, axes_radius=self.radius * 0.12)
        self.axes.append(ax)
        color = meshes.BASE_COLOR if nid == 0 else meshes.link_color(index - 1, getattr(node, "color", None))

        # graphics files
        drawn = []
        for k, fn in enumerate(getattr(node, "filenames", []) or []):
            try:
                mesh = meshes.load_mesh(fn, getattr(node, "mesh_scale", 0.001))
            except Exception as exc:
                log.warning("%s node %s: cannot load %s: %s", self.robot.name, nid, fn, exc)
                self.notes.append(f"cannot load {fn}: {exc}")
                continue
            mname = f"{name}/mesh/{k}"
            own = meshes.has_own_colors(mesh)
            if own and self.opacity >= 1.0:
                mh = sc.add_mesh_trimesh(mname, mesh)
                self._clickable(mh, nid)
            else:  # a translucent copy is drawn in one colour
                mh = self._mesh(mname, mesh.vertices, mesh.faces, color, nid)
            drawn.append(mh)
            self.file_meshes.setdefault(nid, []).append((mname, mh, None if own else color, mesh))
            self._pts.append(meshes.transform_points(pose, mesh.vertices))
        drawn += self._build_visuals(nid, node, name, color, pose)
        self.mesh_nodes[nid] = drawn

        # generated geometry (none for a node marked so: a URDF link without <visual>)
        if getattr(node, "draw_generated", True):
            geom = meshes.generated_geometry(self.robot, nid, self.radius)
        else:
            geom = {"joint": None, "body": None, "rail": None}
        if not drawn:  # what is drawn at home (a node with a file shows the file)
            for part in ("joint", "body", "rail"):
                if geom[part] is not None:
                    self._pts.append(meshes.transform_points(pose, geom[part].vertices))
            if not any(geom[p] is not None for p in ("joint", "body", "rail")):
                self._pts.append(pose[:3, 3][None, :])
        gh = []
        if geom["joint"] is not None:
            jc = meshes.darker(color, 0.55) if nid != 0 else color
            gh.append(self._mesh(f"{name}/geom/joint", geom["joint"].vertices, geom["joint"].faces, jc, nid))
        if geom["body"] is not None:
            g = self._mesh(f"{name}/geom/body", geom["body"].vertices, geom["body"].faces, color, nid)
            gh.append(g)
            self.body_meshes[nid] = (g, color)
        if geom["rail"] is not None:
            gh.append(self._mesh(f"{name}/geom/rail", geom["rail"].vertices, geom["rail"].faces,
                                 RAIL_COLOR, nid))
        if nid in self.robot.frames and getattr(node, "draw_generated", True):  # small axes, generated
            gh.append(sc.add_frame(f"{name}/geom/axes", axes_length=4 * self.radius,
                                   axes_radius=0.25 * self.radius))
        self.geom_nodes[nid] = gh

    def _build_visuals(self, nid: int, node, name: str, color, pose: np.ndarray) -> list[Any]:
        """The node's model Visuals (URDF meshes, primitives) as meshes under its handle, in their
        own colour (else the node's); an unreadable mesh file is a note, the node keeps its
        generated geometry. A part with its own texture image or vertex colours (and no URDF colour)
        is drawn as GLB with them. Mesh files are reported in the log as they are read (n of m)."""
        out = []
        for v in getattr(node, "visuals", ()) or ():
            if v.kind == "mesh":
                self._read += 1
                log.info("%s: reading mesh %d of %d: %s", self.robot.name, self._read, self._files,
                         getattr(v.filename, "name", v.filename))
            parts = visual_parts(v, display_budget(self._files))
            if not parts and v.kind == "mesh":
                label = getattr(node, "node_name", None) or getattr(node, "name", None) or nid
                self.notes.append(f"{self.robot.name} link {label}: cannot read mesh {v.filename} "
                                  "(generated geometry instead)")
            for part in parts:
                pcolor = part.color if part.color is not None else color
                opacity = part.opacity * self.opacity
                kw = {} if opacity >= 1.0 else {"opacity": opacity}
                vname = f"{name}/visual/{len(out)}"
                if part.textured and opacity >= 1.0:  # its texture or colours: GLB, tinted by a halo
                    vh = self.server.scene.add_mesh_trimesh(vname, part.mesh)
                    pcolor = None
                else:
                    vh = self.server.scene.add_mesh_simple(vname, part.mesh.vertices, part.mesh.faces,
                                                           color=pcolor, **kw)
                self._clickable(vh, nid)
                out.append(vh)
                self.file_meshes.setdefault(nid, []).append((vname, vh, pcolor, part.mesh))
                self._pts.append(meshes.transform_points(pose, part.mesh.vertices))
        return out

    def _clickable(self, handle, nid: int) -> None:
        if nid == 0 or self.on_click is None:
            return  # the base is fixed
        on_click = self.on_click

        @handle.on_click
        async def _(event) -> None:
            try:
                on_click(nid, getattr(event, "client_id", None))
            except Exception:
                log.exception("click on node %s", nid)

    # -- showing --------------------------------------------------------------------------
    def apply_visibility(self, show_frames: bool, show_meshes: bool, show_geom: bool) -> None:
        """Frames, graphics files, generated geometry (shown where a node has no file shown)."""
        for ax in self.axes:
            ax.visible = show_frames
        for nid, drawn in self.mesh_nodes.items():
            for mh in drawn:
                mh.visible = show_meshes
            has_mesh = bool(drawn) and show_meshes
            for g in self.geom_nodes.get(nid, []):
                g.visible = show_geom and not has_mesh

    def tint(self, nid: int, color: tuple[int, int, int] | None) -> None:
        """Show node `nid` in a warning colour (None: its own colours again): the generated
        body and plain graphics files take the colour, a file with its own colours (textures,
        vertex colours) gets a translucent halo."""
        bm = self.body_meshes.get(nid)
        if bm is not None:
            bm[0].color = bm[1] if color is None else color
        for mname, mh, own_color, mesh in self.file_meshes.get(nid, []):
            try:
                if own_color is not None:
                    mh.color = own_color if color is None else color
                    continue
                halo = self.halos.get(mname)
                if halo is None:
                    if color is None:
                        continue
                    centre = mesh.bounds.mean(axis=0)
                    verts = centre + 1.06 * (np.asarray(mesh.vertices) - centre)
                    halo = self.server.scene.add_mesh_simple(
                        f"{mname}/halo", verts, mesh.faces, color=color, opacity=HALO_OPACITY,
                        side="double", cast_shadow=False, receive_shadow=False)
                    self.halos[mname] = halo
                if color is not None:
                    halo.color = color
                halo.visible = color is not None
            except Exception:
                log.debug("tint %s", mname, exc_info=True)

    def publish(self, poses: dict[int, np.ndarray]) -> int:
        """Queue the link nodes that moved (inside `server.atomic()`); returns how many were set."""
        n = self.poses.publish(poses)
        if n:  # parallelogram bars follow their links (not counted: they move only when links do)
            for b, hs in self.bars:
                # both bars are their link's frame shifted: its quaternion, from the batch above
                q = tuple(self.poses.quat(poses, b.node).tolist())
                for h, T in zip(hs, b.poses(poses)):
                    fastpose.set_position(h, tuple(T[:3, 3].tolist()))
                    fastpose.set_wxyz(h, q)
        return n

    def remove(self) -> None:
        """Take every node of this view out of the scene."""
        try:
            self.server.scene.remove_by_name(self.root)
        except Exception:
            log.debug("remove %s", self.root, exc_info=True)
