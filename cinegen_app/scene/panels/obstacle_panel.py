"""The "Collision" GUI panel: avoidance on/off, margin and influence distance, shapes on demand, the obstacles (add, size, move, delete).

    Collision avoidance (checkbox) · Margin (mm) · Influence distance (mm) · Show collision shapes
    Obstacle shape (box / sphere / capsule) · Obstacle size (mm) · Add obstacle
    per obstacle: Delete obstacle <id>; a gizmo on it in the scene

The file's top-level obstacles start the list (shared by every robot, each in its own base
frame, as in RAFF); a robot's own obstacles are drawn without a gizmo. Every change repacks the
solver's collision arrays (`CollisionModel.set_obstacles`: swapped between two steps).

    /robots/<robot>/obstacles/<id>         the obstacle's gizmo (base frame pose)
    /robots/<robot>/obstacles/<id>/mesh    its translucent mesh
"""

from __future__ import annotations

import dataclasses
import logging
import threading
from typing import TYPE_CHECKING

import numpy as np
import trimesh
import viser

from ...model import Obstacle
from ...rotations import matrix_to_rpy, quat_wxyz_to_matrix, rpy_to_matrix, matrix_to_quat_wxyz
from ..drawing.collision_view import CollisionView, remove_quietly
from .base import Panel

if TYPE_CHECKING:
    from ..live import LiveRobot
    from .host import PanelHost

log = logging.getLogger(__name__)

OBSTACLE_COLOR = (200, 120, 60)
OBSTACLE_OPACITY = 0.5
KINDS = ("box", "sphere", "capsule")
#: Size fields per kind: how the three numbers of "Obstacle size (mm)" are read.
SIZE_HINT = "box: SX SY SZ; sphere: R; capsule: L R (mm)"


def obstacle_mesh(ob: Obstacle) -> trimesh.Trimesh:
    """The obstacle's mesh in its own frame (capsule axis z, as in RAFF)."""
    if ob.kind == "box":
        return trimesh.creation.box(extents=ob.size[:3])
    if ob.kind == "sphere":
        return trimesh.creation.icosphere(subdivisions=3, radius=ob.size[0])
    return trimesh.creation.capsule(height=ob.size[0], radius=ob.size[1], count=[24, 12])


def size_from_mm(kind: str, mm) -> tuple[float, ...]:
    """The Obstacle size (SI) of a kind from the GUI's three numbers in mm; ValueError naming
    the field when a needed one is not a positive number."""
    v = [float(x) / 1000.0 for x in mm]
    need = {"box": 3, "sphere": 1, "capsule": 2}[kind]
    if not all(np.isfinite(v[:need])) or any(x <= 0 for x in v[:need]):
        raise ValueError(f"Obstacle size (mm): {kind} needs {need} positive number(s) ({SIZE_HINT})")
    return tuple(v[:need])



def _model(r):
    """The collision model of a live robot's solver (`collision.limit.collision_model`)."""
    from ...collision.limit import collision_model
    return collision_model(r.engine.solver)


class CollisionPanel(Panel):
    """The "Collision" folder and every robot's collision view and obstacle nodes."""

    def __init__(self, app: PanelHost):
        super().__init__(app)
        self.views: dict[str, CollisionView] = {}
        self.obstacles: dict[int, Obstacle] = {}
        #: (robot, obstacle id) -> its mesh and its frame (a transform control when it can be dragged)
        self.nodes: dict[tuple[str, int], list[viser.MeshHandle | viser.FrameHandle | viser.TransformControlsHandle]] = {}
        self.rows: dict[int, viser.GuiButtonHandle] = {}  # obstacle id -> its delete button
        self.lock = threading.RLock()
        self._doc = None
        self._gen = 0  # rebuild generation (a late view build of older robots is dropped)

    # -- GUI ----------------------------------------------------------------------------------
    def build(self) -> None:
        g = self.gui
        self.folder = g.add_folder("Collision")
        with self.folder:
            self.enabled = g.add_checkbox("Collision avoidance", True)
            self.margin = g.add_number("Margin (mm)", 10.0, min=0.0, max=500.0, step=1.0)
            self.influence = g.add_number("Influence distance (mm)", 50.0, min=1.0, max=1000.0, step=1.0)
            self.shapes = g.add_checkbox("Show collision shapes", False)
            self.kind = g.add_dropdown("Obstacle shape", KINDS, initial_value="box")
            self.size = g.add_vector3("Obstacle size (mm)", (100.0, 100.0, 100.0), step=1.0, hint=SIZE_HINT)
            self.add_button = g.add_button("Add obstacle")
            self.message = g.add_markdown("")

        @self.enabled.on_update
        async def _(event) -> None:
            if self.app.allow(event.client_id, "collision"):
                self.apply_options()

        for h in (self.margin, self.influence):
            @h.on_update
            async def _(event) -> None:
                if self.app.allow(event.client_id, "collision"):
                    self.apply_options()

        @self.shapes.on_update
        async def _(event) -> None:
            for v in list(self.views.values()):
                v.set_visible(bool(self.shapes.value))
            self.ensure_views()
            self.app.changed.set()

        @self.add_button.on_click
        async def _(event) -> None:
            if not self.app.allow(event.client_id, "collision"):
                return
            try:
                size = size_from_mm(self.kind.value, self.size.value)
            except ValueError as exc:
                self.message.content = f"**{exc}**"
                return
            self.message.content = ""
            threading.Thread(target=self.add_obstacle, args=(self.kind.value, size), daemon=True).start()

    def apply_options(self) -> None:
        """Avoidance on/off, margin and influence distance to every robot's engine and solver."""
        margin = float(self.margin.value) / 1000.0
        influence = float(self.influence.value) / 1000.0
        if not (0.0 <= margin < influence):
            self.message.content = (f"**Margin ({margin * 1000:g} mm) must be below the influence distance "
                                    f"({influence * 1000:g} mm)**")
            return
        self.message.content = ""
        for r in list(self.app.robots):
            o = r.engine.solver.options
            o.collision_margin_m = margin
            o.collision_influence_m = influence
            o.collision_xi_m = min(0.02, influence - margin)
            o.collision_cutoff_m = max(0.1, influence)
            r.engine.set_step_options(avoid=None if self.enabled.value else False)
            v = self.views.get(r.name)
            if v is not None:
                v.set_distances(margin, influence)
        self.app.changed.set()

    # -- robots -------------------------------------------------------------------------------
    def rebuild(self) -> None:
        with self.lock:
            for v in self.views.values():
                self.app.publisher.remove_source(v.publish)
                v.remove()
            self.views.clear()
            for hs in self.nodes.values():
                remove_quietly(hs)
            self.nodes.clear()
            for b in self.rows.values():
                b.remove()
            self.rows.clear()
            robots = list(self.app.robots)
            doc = robots[0].doc if robots else None
            if doc is not self._doc:  # a new file: its top-level obstacles start the list
                self.obstacles = {o.id: o for o in getattr(doc, "obstacles", [])}
                self._doc = doc
            for ob in self.obstacles.values():
                self._add_rows(ob)
            self._gen += 1
            self.apply_options()
        self.ensure_views()

    def _wanted(self, r) -> bool:
        """A robot's collision model is built when it is used: the robot declares shapes or has
        obstacles, the list has some, or the shapes are shown."""
        from ...collision.avoid import wants_avoidance
        return bool(self.obstacles) or bool(self.shapes.value) or wants_avoidance(r.kin)

    def ensure_views(self) -> None:
        """Build the missing views of the robots that need one, off the caller's thread (the
        shapes and the allowed-collision matrix take up to a few seconds); they appear when ready."""
        with self.lock:
            todo = [r for r in self.app.robots if r.name not in self.views and self._wanted(r)]
            gen = self._gen
        if todo:
            threading.Thread(target=self._build_views, args=(gen, todo), name="collision-views",
                             daemon=True).start()

    def _build_views(self, gen: int, robots: list) -> None:
        for r in robots:
            if self.app.stop_event.is_set() or gen != self._gen or r.name in self.views:
                return
            try:
                model = _model(r)  # built here once (then cached)
            except Exception as exc:  # no collision model: the robot works without
                log.warning("collision model of %s: %s", r.name, exc)
                continue
            with self.app.build_lock, self.lock:
                if self.app.stop_event.is_set() or gen != self._gen:
                    return
                try:
                    v = CollisionView(r)
                    v.build()
                    v.set_visible(bool(self.shapes.value))
                    v.set_distances(r.engine.solver.options.collision_margin_m,
                                    r.engine.solver.options.collision_influence_m)
                except Exception as exc:
                    log.warning("collision view of %s: %s", r.name, exc)
                    continue
                self.views[r.name] = v
                self.app.publisher.add_source(v.publish)
                for ob in r.robot.obstacles:
                    self._draw(r, ob, gizmo=False)
                model.set_obstacles(list(self.obstacles.values()))
                self._push()

    def _push(self) -> None:
        """Every robot's solver gets the list (repacked between two steps); nodes redrawn."""
        for r in list(self.app.robots):
            if r.name not in self.views:
                continue
            _model(r).set_obstacles(list(self.obstacles.values()))
            for ob in self.obstacles.values():
                if (r.name, ob.id) not in self.nodes:
                    self._draw(r, ob, gizmo=True)
        self.app.changed.set()

    def _draw(self, r: LiveRobot, ob: Obstacle, gizmo: bool) -> None:
        sc = self.server_scene()
        name = f"{r.root}/obstacles/{ob.id}"
        T = np.eye(4)
        T[:3, :3] = rpy_to_matrix(ob.rpy)
        pos, wxyz = tuple(float(x) for x in ob.xyz), tuple(float(x) for x in matrix_to_quat_wxyz(T[:3, :3]))
        h: viser.FrameHandle | viser.TransformControlsHandle
        if gizmo:
            h = sc.add_transform_controls(name, scale=0.15, position=pos, wxyz=wxyz)
            self._on_gizmo(h, ob.id)
        else:
            h = sc.add_frame(name, show_axes=False, position=pos, wxyz=wxyz)
        mesh = obstacle_mesh(ob)
        m = sc.add_mesh_simple(f"{name}/mesh", mesh.vertices, mesh.faces, color=OBSTACLE_COLOR,
                               opacity=OBSTACLE_OPACITY)
        self.nodes[(r.name, ob.id)] = [m, h]

    def server_scene(self) -> viser.SceneApi:
        return self.app.server.scene

    def _on_gizmo(self, h: viser.TransformControlsHandle, oid: int) -> None:
        @h.on_update
        async def _(event) -> None:
            if not self.app.allow(event.client_id, "collision"):
                return
            ob = self.obstacles.get(oid)
            if ob is None:
                return
            p = np.asarray(h.position, dtype=float)
            if not (np.all(np.isfinite(p)) and np.all(np.abs(p) < 1000.0)):
                return  # an absurd client pose is ignored
            rpy = tuple(float(x) for x in matrix_to_rpy(quat_wxyz_to_matrix(h.wxyz)))
            self.move_obstacle(oid, tuple(float(x) for x in p), rpy)

    def _add_rows(self, ob: Obstacle) -> None:
        with self.folder:
            b = self.gui.add_button(f"Delete obstacle {ob.id}",
                                    hint=f"{ob.kind} {', '.join(f'{x * 1000:g}' for x in ob.size)} mm")
        self.rows[ob.id] = b

        @b.on_click
        async def _(event) -> None:
            if self.app.allow(event.client_id, "collision"):
                threading.Thread(target=self.delete_obstacle, args=(ob.id,), daemon=True).start()

    # -- obstacle changes (any thread) --------------------------------------------------------
    def add_obstacle(self, kind: str, size, xyz=None, rpy=(0.0, 0.0, 0.0)) -> Obstacle:
        """A new obstacle in front of the robots (or at xyz, base frame, m)."""
        with self.lock:
            oid = max([0, *self.obstacles, *(o.id for r in self.app.robots for o in r.robot.obstacles)]) + 1
            if xyz is None:
                ext = max((r.extent for r in self.app.robots), default=1.0)
                xyz = (0.5 * ext, 0.0, 0.25 * ext)
            ob = Obstacle(oid, kind, tuple(size), tuple(float(x) for x in xyz), tuple(rpy))
            self.obstacles[oid] = ob
            self._add_rows(ob)
            self._push()
            self.ensure_views()
            return ob

    def move_obstacle(self, oid: int, xyz, rpy) -> None:
        with self.lock:
            ob = self.obstacles[oid]
            self.obstacles[oid] = dataclasses.replace(ob, xyz=tuple(xyz), rpy=tuple(rpy))
            for r in list(self.app.robots):
                if r.name in self.views:
                    _model(r).set_obstacles(list(self.obstacles.values()))
                    r.engine.wake()
            self.app.changed.set()

    def delete_obstacle(self, oid: int) -> None:
        with self.lock:
            if self.obstacles.pop(oid, None) is None:
                return
            for key in [k for k in self.nodes if k[1] == oid]:
                remove_quietly(self.nodes.pop(key))
            b = self.rows.pop(oid, None)
            if b is not None:
                b.remove()
            self._push()
