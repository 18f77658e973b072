"""The viser scene: robots, gizmos as virtual sensors, the GUI panel, the pose publisher.

`App(server, sources, rate)` owns every viser handle. One `RobotView` per robot shown:
its `Kinematics`, its `Engine` (own fixed-rate thread), its scene nodes and gizmos.

Scene tree (documented in docs/scene.md; the e2e client relies on it):

    /robots/<robot>                 frame: the robot's placement in the world (offset along y)
    /robots/<robot>/base            the base (node 0), identity in the robot frame
    /robots/<robot>/links/<id>      link or frame <id>: base_T_node (robot base frame)
        .../axes                    its frame axes ("Show frames")
        .../mesh/<k>                graphics file k ("Show meshes")
        .../geom/joint|body|rail    generated Kleinfinger geometry ("Show generated geometry")
    /robots/<robot>/gizmos/<id>     transform controls driving node <id> (robot base frame)
        .../status                  small sphere: green ok, orange limited, red unreachable

Poses are published by one thread at display rate (<= 60 Hz; immediately after an idle
period), one batch in `server.atomic()` then `server.flush()`, only nodes that moved.
"""

from __future__ import annotations

import logging
import math
import re
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import viser

from ..engine import Engine
from ..sensors.gizmo import GizmoSensor, matrix_to_quat_wxyz
from . import goals
from . import gui as G
from . import meshes as M
from . import plates as PL
from . import plots as PLOTS
from .progress import progress

log = logging.getLogger(__name__)

DISPLAY_RATE_HZ = 60.0
GUI_RATE_HZ = 5.0
#: Refresh rate of the serial devices' status texts, Hz.
DEVICE_RATE_HZ = 2.0
#: Target error above which a dragged link is shown as unreachable, m.
WARN_ERROR_M = 0.005
#: How long the error must last before the warning shows (a fast drag lags briefly), s.
WARN_DELAY_S = 0.3
#: A published pose is re-sent only when it moved by more than this (m; quaternion components).
POSE_EPS = 1e-7
STATUS_COLORS = {"ok": (60, 200, 90), "limited": M.WARNING_COLOR, "unreachable": M.ERROR_COLOR}


def safe_name(name: str) -> str:
    """A robot name usable as one scene-tree path component."""
    s = re.sub(r"[^A-Za-z0-9_.-]+", "_", str(name)).strip("_")
    return s or "robot"


@dataclass
class Source:
    """Where a document comes from: a RAFF file (or an already parsed document)."""

    label: str
    path: Path | None
    doc: Any = None
    mtime: float = 0.0


@dataclass
class Constraint:
    """A sensor constraint on one node: its gizmo and its selectable sensors."""

    node: int
    options: list[str]  # dropdown entries: "gizmo", "sensor <id> (<device>)", "free"
    choice: str
    runtime: bool
    gizmo_sensor: GizmoSensor
    translation: int
    rotation: int
    handle: Any = None  # TransformControlsHandle
    marker: Any = None  # status sphere
    dragging: set = field(default_factory=set)  # client ids dragging it
    warn_since: float | None = None
    level: str = "ok"
    last_pose: np.ndarray | None = None  # last accepted gizmo pose (restored on rejection)
    gui: list = field(default_factory=list)  # GUI handles (dropdown, remove button)


class RobotView:
    """One robot in the scene: kinematics, engine, nodes, gizmos, constraints."""

    def __init__(self, app: "App", doc, robot, offset: np.ndarray, label_prefix: str, extent: float):
        from .. import Kinematics

        self.app = app
        self.server: viser.ViserServer = app.server
        self.doc = doc
        self.robot = robot
        self.name = safe_name(robot.name)
        self.root = f"/robots/{self.name}"
        self.prefix = label_prefix
        self.kin = Kinematics(robot)
        self.engine = Engine(self.kin, rate=app.rate)
        self.engine.subscribe(app.changed)
        self.offset = offset
        self.extent = extent
        self.radius = M.geometry_radius(extent)
        self.has_loops = bool(robot.loops)
        self.joints = list(self.kin.joints)
        self.node_handles: dict[int, Any] = {}
        self.axes: list[Any] = []
        self.mesh_nodes: dict[int, list[Any]] = {}
        self.geom_nodes: dict[int, list[Any]] = {}
        self.body_meshes: dict[int, tuple[Any, tuple[int, int, int]]] = {}
        # graphics-file meshes by node: (name, handle, its colour or None when the file has its
        # own colours, the mesh in the node frame); tinted / haloed with the warning colour
        self.file_meshes: dict[int, list[tuple[str, Any, Any, Any]]] = {}
        self.halos: dict[str, Any] = {}  # mesh name -> its warning halo (created on first use)
        self.root_handle = None
        self.lift = 0.0  # z added to the placement so the robot stands on the grid at home
        self.bounds = (np.zeros(3), np.zeros(3))  # (lo, hi) of the drawn geometry at home, base frame
        self.hull = np.zeros((1, 3))  # convex-hull vertices of that geometry, base frame
        self.constraints: dict[int, Constraint] = {}
        self.sensors: dict[int, Any] = {}  # serial sensors by id
        self.published: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        # link nodes' last published poses, vectorised (built from `published` on first use)
        self._pub_ids: list[int] | None = None
        self._pub_handles: list[Any] = []
        self._pub_names: list[str] = []
        self._pub_p = np.zeros((0, 3))
        self._pub_q = np.zeros((0, 4))
        self.dragged: int | None = None  # node whose task the singularity panel shows
        self.sigma_ref: dict[tuple, tuple[int, float]] = {}  # (node, #sv) -> (rank, sigma_min) at first sight
        self.sigma_now = 1.0  # the reference of the last singularity() call
        self.lock = threading.RLock()
        self.gui_handles: list[Any] = []
        self.constraint_folder = None
        self.sliders: dict[int, Any] = {}
        self.slider_touched: dict[int, float] = {}
        self.status_md = None
        self.table_md = None
        self.sing_bar = None
        self.sing_md = None

    # -- building -------------------------------------------------------------------------
    def build(self) -> None:
        sc = self.server.scene
        self.root_handle = sc.add_frame(self.root, show_axes=False, position=tuple(self.offset))
        sc.add_frame(f"{self.root}/links", show_axes=False)
        sc.add_frame(f"{self.root}/gizmos", show_axes=False)
        poses = self.engine.poses()
        nodes = [0] + sorted(list(self.robot.links) + list(self.robot.frames))
        self._pts: list[np.ndarray] = []
        n_files = sum(len(getattr(self.robot.node(n), "filenames", []) or []) for n in nodes)
        with progress(self.server, f"Loading meshes of {self.robot.name}", total=n_files) as prog:
            done = 0
            for k, nid in enumerate(nodes):
                self._build_node(nid, k, poses.get(nid, np.eye(4)))
                done += len(getattr(self.robot.node(nid), "filenames", []) or [])
                prog.update(done, text=f"node {nid}")
        self._build_plates(poses)
        pts = np.vstack(self._pts) if self._pts else np.zeros((1, 3))
        self.bounds = (pts.min(axis=0), pts.max(axis=0))
        self.hull = M.hull_points(pts)  # what the initial camera must see
        del self._pts
        # stand on the grid: a robot whose geometry reaches below z = 0 at home (a Delta hangs
        # below its base) is lifted by the placement frame; link poses stay in the base frame
        self.lift = max(0.0, -float(self.bounds[0][2]))
        if self.lift > 0.0:
            self.offset = np.array(self.offset, dtype=float) + np.array([0.0, 0.0, self.lift])
            self.root_handle.position = tuple(float(x) for x in self.offset)
        self._build_sensors()
        self._build_constraints()
        self.apply_visibility()

    def _build_plates(self, poses: dict) -> None:
        """Plates of the platforms and the base, Delta forearms as parallelograms (plates.py)."""
        sc = self.server.scene
        for p in PL.robot_plates(self.robot, self.kin, thickness=1.2 * self.radius, margin=2.5 * self.radius):
            g = sc.add_mesh_simple(f"{self.node_name(p.node)}/geom/plate", p.mesh.vertices, p.mesh.faces,
                                   color=p.color)
            self._clickable(g, p.node)
            self.geom_nodes.setdefault(p.node, []).append(g)
        self.bars = []
        found = PL.parallelograms(self.robot, 0.7 * self.radius)
        if found:
            sc.add_frame(f"{self.root}/bars", show_axes=False)
        for b in found:
            body = self.body_meshes.get(b.node)
            if body is not None:
                body[0].visible = False  # the two bars replace the forearm
                self.geom_nodes[b.node] = [h for h in self.geom_nodes.get(b.node, []) if h is not body[0]]
            color = body[1] if body is not None else M.BASE_COLOR
            hs = []
            for k, T in enumerate(b.poses(poses)):
                hs.append(sc.add_mesh_simple(f"{self.root}/bars/{b.node}/{k}", b.mesh.vertices, b.mesh.faces,
                                             color=color, position=tuple(T[:3, 3]),
                                             wxyz=tuple(matrix_to_quat_wxyz(T[:3, :3]))))
                self._clickable(hs[-1], b.node)
            self.geom_nodes.setdefault(b.node, []).extend(hs)
            self.bars.append((b, hs))

    def node_name(self, nid: int) -> str:
        return f"{self.root}/base" if nid == 0 else f"{self.root}/links/{nid}"

    def _build_node(self, nid: int, index: int, pose: np.ndarray) -> None:
        sc = self.server.scene
        node = self.robot.node(nid)
        name = self.node_name(nid)
        h = sc.add_frame(name, show_axes=False, position=tuple(pose[:3, 3]),
                         wxyz=tuple(matrix_to_quat_wxyz(pose[:3, :3])))
        self.node_handles[nid] = h
        self.published[name] = (pose[:3, 3].copy(), matrix_to_quat_wxyz(pose[:3, :3]))
        ax = sc.add_frame(f"{name}/axes", axes_length=2.5 * self.radius * 2, axes_radius=self.radius * 0.12)
        self.axes.append(ax)
        color = M.BASE_COLOR if nid == 0 else M.link_color(index - 1, getattr(node, "color", None))

        # graphics files
        meshes = []
        for k, fn in enumerate(getattr(node, "filenames", []) or []):
            try:
                mesh = M.load_mesh(fn, getattr(node, "mesh_scale", 0.001))
            except Exception as exc:
                log.warning("%s node %s: cannot load %s: %s", self.robot.name, nid, fn, exc)
                self.app.notes.append(f"cannot load {fn}: {exc}")
                continue
            mname = f"{name}/mesh/{k}"
            own = M.has_own_colors(mesh)
            if own:
                mh = sc.add_mesh_trimesh(mname, mesh)
            else:
                mh = sc.add_mesh_simple(mname, mesh.vertices, mesh.faces, color=color)
            self._clickable(mh, nid)
            meshes.append(mh)
            self.file_meshes.setdefault(nid, []).append((mname, mh, None if own else color, mesh))
            self._pts.append(M.transform_points(pose, mesh.vertices))
        self.mesh_nodes[nid] = meshes

        # generated geometry
        geom = M.generated_geometry(self.robot, nid, self.radius)
        if not meshes:  # what is drawn at home (a node with a file shows the file)
            for part in ("joint", "body", "rail"):
                if geom[part] is not None:
                    self._pts.append(M.transform_points(pose, geom[part].vertices))
            if not any(geom[p] is not None for p in ("joint", "body", "rail")):
                self._pts.append(pose[:3, 3][None, :])
        gh = []
        if geom["joint"] is not None:
            jc = M.darker(color, 0.55) if nid != 0 else color
            g = sc.add_mesh_simple(f"{name}/geom/joint", geom["joint"].vertices, geom["joint"].faces,
                                   color=jc)
            self._clickable(g, nid)
            gh.append(g)
        if geom["body"] is not None:
            g = sc.add_mesh_simple(f"{name}/geom/body", geom["body"].vertices, geom["body"].faces, color=color)
            self._clickable(g, nid)
            gh.append(g)
            self.body_meshes[nid] = (g, color)
        if geom["rail"] is not None:
            g = sc.add_mesh_simple(f"{name}/geom/rail", geom["rail"].vertices, geom["rail"].faces,
                                   color=(170, 175, 185))
            self._clickable(g, nid)
            gh.append(g)
        if nid in self.robot.frames:  # frames as small axes, part of the generated geometry
            gh.append(sc.add_frame(f"{name}/geom/axes", axes_length=4 * self.radius,
                                   axes_radius=0.25 * self.radius))
        self.geom_nodes[nid] = gh

    def _clickable(self, handle, nid: int) -> None:
        if nid == 0:
            return  # the base is fixed

        @handle.on_click
        async def _(event) -> None:
            try:
                self.on_link_click(nid)
            except Exception:
                log.exception("click on node %s", nid)

    def apply_visibility(self) -> None:
        show_frames, show_meshes, show_geom = self.app.show_frames, self.app.show_meshes, self.app.show_geom
        for ax in self.axes:
            ax.visible = show_frames
        for nid, meshes in self.mesh_nodes.items():
            for mh in meshes:
                mh.visible = show_meshes
            has_mesh = bool(meshes) and show_meshes
            for g in self.geom_nodes.get(nid, []):
                g.visible = show_geom and not has_mesh

    def _build_sensors(self) -> None:
        for sid, spec in self.doc.sensors.items():
            if spec.device in ("spaceball", "magellan") and spec.port:
                used = any(sid in c.sensors for c in self.robot.sensor_constraints)
                if not used:
                    continue
                try:
                    from ..sensors.serial_port import SerialDeviceSensor
                    s = SerialDeviceSensor(sid, spec.port, device=spec.device, baud=spec.baud,
                                           translation=spec.translation, rotation=spec.rotation)
                    s.start()
                    self.sensors[sid] = s
                except Exception as exc:  # a missing driver or port must not stop the app
                    log.warning("sensor %s (%s on %s) unavailable: %s", sid, spec.device, spec.port, exc)
                    self.app.notes.append(f"sensor {sid} ({spec.device} on {spec.port}) unavailable: {exc}")

    def _build_constraints(self) -> None:
        declared: list[tuple[int, tuple[int, ...]]] = [(c.node, tuple(c.sensors)) for c in self.robot.sensor_constraints]
        # every gizmo sensor of the file without a constraint naming it: nothing to attach to;
        # gizmo sensors named by a constraint get that constraint's gizmo
        for node, sensors in declared:
            if node == 0 or node in self.constraints:
                continue
            if node not in self.node_handles:
                continue
            self.add_constraint(node, sensors, runtime=False)

    # -- constraints ------------------------------------------------------------------------
    def _sensor_label(self, sid: int) -> str:
        spec = self.doc.sensors.get(sid)
        dev = spec.device if spec else "?"
        return f"sensor {sid} ({dev})"

    def add_constraint(self, node: int, sensors: tuple[int, ...] = (), runtime: bool = True) -> Constraint:
        """Give `node` a gizmo and a constraint entry. Declared constraints start on their
        first non-zero sensor; a clicked link starts on its gizmo."""
        with self.lock:
            if node in self.constraints:
                return self.constraints[node]
            gizmo_specs = [self.doc.sensors[s] for s in sensors if s in self.doc.sensors
                           and self.doc.sensors[s].device == "gizmo"]
            if gizmo_specs:
                t, r, gid = gizmo_specs[0].translation, gizmo_specs[0].rotation, gizmo_specs[0].id
            else:
                (t, r), gid = goals.CLICK_DOF, 0
            if t == 0 and r == 0:
                t = 3
            options = ["gizmo"]
            for s in sensors:
                if s != 0 and s in self.doc.sensors and self.doc.sensors[s].device != "gizmo":
                    options.append(self._sensor_label(s))
            options.append("free")
            first = next((s for s in sensors if s != 0), None)
            if runtime:
                choice = "gizmo"
            elif first is None:
                choice = "free"
            elif self.doc.sensors.get(first) is not None and self.doc.sensors[first].device != "gizmo":
                choice = self._sensor_label(first)
            else:
                choice = "gizmo"
            c = Constraint(node=node, options=options, choice=choice, runtime=runtime,
                           gizmo_sensor=GizmoSensor(gid, t, r, name=f"gizmo {node}"),
                           translation=t, rotation=r)
            self.constraints[node] = c
            self._make_gizmo(c)
            self._apply_choice(c)
        self.app.rebuild_constraint_gui(self)
        return c

    def remove_constraint(self, node: int) -> None:
        with self.lock:
            c = self.constraints.pop(node, None)
            if c is None:
                return
            self.engine.detach(node)
            if c.level != "ok":  # no constraint, no warning: the link takes its own colour again
                bm = self.body_meshes.get(node)
                if bm is not None:
                    bm[0].color = bm[1]
                self._tint_files(node, "ok")
            for h in (c.marker, c.handle):
                try:
                    if h is not None:
                        h.remove()
                except Exception:
                    pass
            if self.dragged == node:
                self.dragged = None
        self.app.rebuild_constraint_gui(self)

    def set_choice(self, node: int, choice: str) -> None:
        with self.lock:
            c = self.constraints.get(node)
            if c is None or choice not in c.options:
                return
            c.choice = choice
            self._apply_choice(c)

    def _apply_choice(self, c: Constraint) -> None:
        if c.choice == "free":
            self.engine.detach(c.node)
        elif c.choice == "gizmo":
            self.engine.attach(c.node, c.gizmo_sensor, c.translation, c.rotation)
        else:
            sid = int(c.choice.split()[1])
            s = self.sensors.get(sid)
            spec = self.doc.sensors.get(sid)
            if s is None or spec is None:
                self.engine.detach(c.node)  # the device is not available: the node is free
            else:
                self.engine.attach(c.node, s, spec.translation, spec.rotation)

    def _make_gizmo(self, c: Constraint) -> None:
        sc = self.server.scene
        pose = self.engine.poses()[c.node]
        name = f"{self.root}/gizmos/{c.node}"
        h = sc.add_transform_controls(
            name, scale=max(0.05, 0.22 * self.extent), line_width=3.0,
            disable_rotations=(c.rotation == 0), depth_test=False, opacity=0.9,
            position=tuple(pose[:3, 3]), wxyz=tuple(matrix_to_quat_wxyz(pose[:3, :3])))
        c.handle = h
        c.last_pose = pose.copy()
        self.published[name] = (pose[:3, 3].copy(), matrix_to_quat_wxyz(pose[:3, :3]))
        m = M.capsule_between([0, 0, 0], [0, 0, 1e-4], 0.6 * self.radius)
        c.marker = sc.add_mesh_simple(f"{name}/status", m.vertices, m.faces, color=STATUS_COLORS["ok"])

        @h.on_update
        async def _(event) -> None:  # async: runs in the event loop, phase order preserved
            try:
                self.on_gizmo(c, event)
            except Exception:
                log.exception("gizmo %s", c.node)

    def on_gizmo(self, c: Constraint, event) -> None:
        with self.lock:  # not interleaved with remove_constraint (another thread)
            if self.constraints.get(c.node) is not c:
                # a late update of a removed gizmo (viser still delivers the drag in flight):
                # re-attaching would leave a target nobody can see or remove
                c.dragging.discard(event.client_id)
                return
            self._on_gizmo(c, event)

    def _on_gizmo(self, c: Constraint, event) -> None:  # caller holds self.lock
        h = event.target
        phase = getattr(event, "phase", "update")
        cid = event.client_id
        if phase == "start":
            c.dragging.add(cid)
            self.dragged = c.node
            if c.choice != "gizmo":  # grabbing the gizmo means "move this": drive it by the gizmo
                c.choice = "gizmo"
                self._apply_choice(c)
                self.app.sync_constraint_gui(self, c)
        ok = c.gizmo_sensor.push_pose(h.position, h.wxyz)
        if ok:
            c.last_pose = M_pose(h.position, h.wxyz)
            if c.node not in self.engine.attachments():
                c.choice = "gizmo"
                self._apply_choice(c)
                c.gizmo_sensor.push_pose(h.position, h.wxyz)
            self.engine.wake()  # solve the new pose now, not at the engine's next deadline
        else:
            self.app.rejected += 1
            # restore the last good pose on the server (and so for the other clients)
            lp = c.last_pose if c.last_pose is not None else self.engine.poses()[c.node]
            h.position = tuple(lp[:3, 3])
            h.wxyz = tuple(matrix_to_quat_wxyz(lp[:3, :3]))
        if phase == "end":
            c.dragging.discard(cid)
            # snap: the publisher moves a released gizmo onto its link's actual pose
            self.published.pop(f"{self.root}/gizmos/{c.node}", None)
            self.app.changed.set()
        # (no wake-up on updates: the engine wakes the publisher when q changes, and an
        # early empty publish would delay the real one by a display frame)

    def on_link_click(self, nid: int) -> None:
        if nid not in self.constraints:
            self.add_constraint(nid, (), runtime=True)
        self.dragged = nid

    # -- publishing -------------------------------------------------------------------------
    def publish(self) -> int:
        """Queue pose updates of nodes and released gizmos that moved (inside atomic());
        returns how many nodes were set (0: nothing to send).

        The link nodes are compared in one vectorised pass against what was last published
        (a viser setter costs tens of microseconds: only nodes that moved are set, and only
        the part of the pose that moved); their children (axes, meshes, geometry) follow."""
        poses = self.engine.poses()
        n = self._publish_nodes(poses)
        if n:  # parallelogram bars follow their links (not counted: they move only when links do)
            for b, hs in getattr(self, "bars", ()):
                for k, T in enumerate(b.poses(poses)):
                    self._set_pose(f"{self.root}/bars/{b.node}/{k}", hs[k], T)
        with self.lock:
            cons = list(self.constraints.values())
        for c in cons:
            if c.dragging or c.handle is None:
                continue
            T = poses.get(c.node)
            if T is not None:
                n += self._set_pose(f"{self.root}/gizmos/{c.node}", c.handle, T)
        return n

    def _publish_nodes(self, poses: dict) -> int:
        ids = self._pub_ids
        if ids is None or len(ids) != len(self.node_handles):
            self._init_pub_cache()
            ids = self._pub_ids
        if not ids:
            return 0
        try:
            T = np.stack([poses[nid] for nid in ids])
        except KeyError:  # a node without a pose (not expected): the per-node path
            return sum(self._set_pose(self.node_name(nid), h, poses[nid])
                       for nid, h in self.node_handles.items() if nid in poses)
        P = np.ascontiguousarray(T[:, :3, 3], dtype=float)
        Q = quats_wxyz(T[:, :3, :3])
        last_p, last_q = self._pub_p, self._pub_q
        dp = np.abs(P - last_p).max(axis=1)
        dq = np.minimum(np.abs(Q - last_q).max(axis=1), np.abs(Q + last_q).max(axis=1))
        # (NaN compares False: a non-finite pose would be sent, as before)
        move_p = ~(dp <= POSE_EPS)
        move_q = ~(dq <= POSE_EPS)
        moved = np.flatnonzero(move_p | move_q)
        if moved.size == 0:
            return 0
        pl, ql = P.tolist(), Q.tolist()
        handles, names = self._pub_handles, self._pub_names
        for k in moved.tolist():
            h = handles[k]
            if move_p[k]:
                _set_position(h, names[k], tuple(pl[k]))
            if move_q[k]:
                _set_wxyz(h, names[k], tuple(ql[k]))
        # only what was sent becomes the reference (a part left unsent cannot drift away)
        last_p[move_p] = P[move_p]
        last_q[move_q] = Q[move_q]
        return int(moved.size)

    def _init_pub_cache(self) -> None:
        """The link nodes in a fixed order with the poses last published (from `published`)."""
        self._pub_ids = list(self.node_handles)
        self._pub_handles = [self.node_handles[nid] for nid in self._pub_ids]
        self._pub_names = [self.node_name(nid) for nid in self._pub_ids]
        n = len(self._pub_ids)
        self._pub_p = np.full((n, 3), np.nan)
        self._pub_q = np.full((n, 4), np.nan)
        for k, nid in enumerate(self._pub_ids):
            last = self.published.pop(self.node_name(nid), None)
            if last is not None:
                self._pub_p[k], self._pub_q[k] = last[0], last[1]

    def _set_pose(self, name: str, h, T: np.ndarray) -> int:
        p = np.asarray(T[:3, 3], dtype=float)
        q = matrix_to_quat_wxyz(T[:3, :3])
        last = self.published.get(name)
        if last is not None:
            dp = float(np.abs(last[0] - p).max())
            dq = min(float(np.abs(last[1] - q).max()), float(np.abs(last[1] + q).max()))
            if dp <= POSE_EPS and dq <= POSE_EPS:
                return 0
        self.published[name] = (p, q)
        h.position = tuple(float(v) for v in p)
        h.wxyz = tuple(float(v) for v in q)
        return 1

    # -- status -----------------------------------------------------------------------------
    def update_warnings(self, now: float) -> None:
        """Colour each gizmo's status marker (and the link's generated body)."""
        res = self.engine.last_result
        status = getattr(res, "status", None)
        poses = self.engine.poses()
        with self.lock:
            cons = list(self.constraints.values())
        for c in cons:
            tgt = self.engine.target(c.node)
            level = "ok"
            if tgt is not None and c.node in poses:
                err = float(np.linalg.norm(tgt[:3, 3] - poses[c.node][:3, 3]))
                if err > WARN_ERROR_M:
                    if c.warn_since is None:
                        c.warn_since = now
                    if now - c.warn_since >= WARN_DELAY_S:
                        level = "unreachable"
                else:
                    c.warn_since = None
                if level == "ok" and status in ("limited", "stalled") and c.dragging:
                    level = "limited"
            else:
                c.warn_since = None
            with self.lock:  # remove_constraint (another thread) restores the colours
                if level == c.level or self.constraints.get(c.node) is not c:
                    continue
                c.level = level
                if c.marker is not None:
                    c.marker.color = STATUS_COLORS[level]
                bm = self.body_meshes.get(c.node)
                if bm is not None:
                    bm[0].color = bm[1] if level == "ok" else STATUS_COLORS[level]
                self._tint_files(c.node, level)

    def _tint_files(self, nid: int, level: str) -> None:
        """Warning colour on a node's graphics files: a plain mesh takes the colour, a mesh
        with its own colours (textures, vertex colours) gets a translucent halo."""
        for mname, mh, color, mesh in self.file_meshes.get(nid, []):
            try:
                if color is not None:
                    mh.color = color if level == "ok" else STATUS_COLORS[level]
                    continue
                halo = self.halos.get(mname)
                if halo is None:
                    if level == "ok":
                        continue
                    centre = mesh.bounds.mean(axis=0)
                    verts = centre + 1.06 * (np.asarray(mesh.vertices) - centre)
                    halo = self.server.scene.add_mesh_simple(
                        f"{mname}/halo", verts, mesh.faces, color=STATUS_COLORS[level], opacity=0.45,
                        side="double", cast_shadow=False, receive_shadow=False)
                    self.halos[mname] = halo
                if level != "ok":
                    halo.color = STATUS_COLORS[level]
                halo.visible = level != "ok"
            except Exception:
                log.debug("tint %s", mname, exc_info=True)

    def singularity(self) -> tuple[float | None, float | None, int | None]:
        """(smallest singular value, manipulability, node) of the dragged link's task.

        The task: with loops, the solver's target Jacobian projected on the loop constraints'
        null space (`result.singular_values`); without, the rows of kin.jacobian(q, node) the
        node's sensor drives. Directions that are already singular when first measured (a
        planar mechanism cannot move its point out of plane) are left out: the panel shows how
        much of the rank the robot had it is losing."""
        node = self.dragged
        if node is None:
            cons = sorted(self.constraints)
            node = cons[0] if cons else None
        sv = None
        if self.has_loops:
            res = self.engine.last_result
            raw = getattr(res, "singular_values", None)
            if raw is not None and len(np.atleast_1d(raw)):
                sv = np.sort(np.atleast_1d(np.asarray(raw, dtype=float)))[::-1]
        if sv is None and node is not None:
            c = self.constraints.get(node)
            rows = slice(0, 3) if (c is not None and c.rotation == 0) else slice(0, 6)
            J = np.asarray(self.kin.jacobian(self.engine.q, node), dtype=float)[rows]
            sv = G.task_singular_values(J)
        if sv is None or sv.size == 0:
            return None, None, node
        key = (node, int(sv.size))
        if key not in self.sigma_ref:
            top = float(sv[0]) if sv[0] > 0 else 0.0
            rank = int(np.sum(sv > max(1e-9, 1e-6 * top)))
            ref = float(sv[rank - 1]) if rank else 1.0
            self.sigma_ref[key] = (rank, ref)
        rank, ref = self.sigma_ref[key]
        self.sigma_now = ref
        use = sv[:max(rank, 1)]
        return float(np.min(use)), G.manipulability(use), node

    # -- lifecycle --------------------------------------------------------------------------
    def start(self) -> None:
        self.engine.start()

    def close(self) -> None:
        self.engine.stop()
        for s in self.sensors.values():
            try:
                s.close()
            except Exception:
                log.exception("closing sensor %s", getattr(s, "name", "?"))
        self.sensors.clear()

    def plot_source(self) -> PLOTS.EngineSource:
        """What the Plots panel reads of this robot (σ_min: the singularity panel's task)."""
        def sigma():
            smin, _, _ = self.singularity()
            return smin, G.AMBER_FRACTION * self.sigma_now
        return PLOTS.EngineSource(self.engine, self.robot, sigma=sigma)

    def remove_nodes(self) -> None:
        try:
            self.server.scene.remove_by_name(self.root)
        except Exception:
            log.debug("remove %s", self.root, exc_info=True)


def camera_rotation(position, look_at, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """base_R_camera (OpenGL axes: x right, y up, z toward the viewer) of a camera at
    `position` looking at `look_at` with `up` up."""
    z = np.asarray(position, dtype=float) - np.asarray(look_at, dtype=float)
    z /= np.linalg.norm(z)
    x = np.cross(np.asarray(up, dtype=float), z)
    if np.linalg.norm(x) < 1e-9:
        x = np.cross([0.0, 1.0, 0.0], z)
    x /= np.linalg.norm(x)
    return np.stack([x, np.cross(z, x), z], axis=1)


def _attr(obj, name: str) -> float | None:
    """A float attribute of a solver result (None when absent or not a number)."""
    try:
        return float(getattr(obj, name))
    except (AttributeError, TypeError, ValueError):
        return None


def _fast_pose_ok(h) -> bool:
    """Whether `h` has viser 1.1.1's scene-handle internals the fast pose path relies on."""
    impl = getattr(h, "_impl", None)
    return (impl is not None and not getattr(impl, "removed", True)
            and isinstance(getattr(impl, "position", None), np.ndarray)
            and isinstance(getattr(impl, "wxyz", None), np.ndarray)
            and callable(getattr(getattr(impl, "api", None), "_queue_scene_message", None)))


_SetPosition = getattr(getattr(viser, "_messages", None), "SetPositionMessage", None)
_SetOrientation = getattr(getattr(viser, "_messages", None), "SetOrientationMessage", None)


def _set_position(h, name: str, p: tuple) -> None:
    """`h.position = p` without the setter's validation and closeness test (~30 us a call;
    the publisher has already compared against what it last sent): the handle's state is
    updated in place and the same SetPositionMessage is queued. Falls back to the setter
    when the handle does not look like a viser 1.1.1 scene handle."""
    if _SetPosition is not None and _fast_pose_ok(h):
        impl = h._impl
        impl.position[:] = p
        impl.api._queue_scene_message(_SetPosition(impl.name, p))
    else:
        h.position = p


def _set_wxyz(h, name: str, q: tuple) -> None:
    """`h.wxyz = q`, the fast path of `_set_position`."""
    if _SetOrientation is not None and _fast_pose_ok(h):
        impl = h._impl
        impl.wxyz[:] = q
        impl.api._queue_scene_message(_SetOrientation(impl.name, q))
    else:
        h.wxyz = q


def quats_wxyz(R: np.ndarray) -> np.ndarray:
    """Unit quaternions (w, x, y, z, w >= 0) of a stack of rotation matrices (n, 3, 3): the
    vectorised `matrix_to_quat_wxyz` (same branches of Shepperd's method)."""
    R = np.asarray(R, dtype=float)
    n = R.shape[0]
    q = np.empty((n, 4))
    m00, m11, m22 = R[:, 0, 0], R[:, 1, 1], R[:, 2, 2]
    tr = m00 + m11 + m22
    b0 = tr > 0
    b1 = ~b0 & (m00 > m11) & (m00 > m22)
    b2 = ~b0 & ~b1 & (m11 > m22)
    b3 = ~(b0 | b1 | b2)
    if b0.any():
        r = R[b0]
        s = 2.0 * np.sqrt(tr[b0] + 1.0)
        q[b0] = np.stack([0.25 * s, (r[:, 2, 1] - r[:, 1, 2]) / s, (r[:, 0, 2] - r[:, 2, 0]) / s,
                          (r[:, 1, 0] - r[:, 0, 1]) / s], axis=1)
    if b1.any():
        r = R[b1]
        s = 2.0 * np.sqrt(1.0 + r[:, 0, 0] - r[:, 1, 1] - r[:, 2, 2])
        q[b1] = np.stack([(r[:, 2, 1] - r[:, 1, 2]) / s, 0.25 * s, (r[:, 0, 1] + r[:, 1, 0]) / s,
                          (r[:, 0, 2] + r[:, 2, 0]) / s], axis=1)
    if b2.any():
        r = R[b2]
        s = 2.0 * np.sqrt(1.0 + r[:, 1, 1] - r[:, 0, 0] - r[:, 2, 2])
        q[b2] = np.stack([(r[:, 0, 2] - r[:, 2, 0]) / s, (r[:, 0, 1] + r[:, 1, 0]) / s, 0.25 * s,
                          (r[:, 1, 2] + r[:, 2, 1]) / s], axis=1)
    if b3.any():
        r = R[b3]
        s = 2.0 * np.sqrt(1.0 + r[:, 2, 2] - r[:, 0, 0] - r[:, 1, 1])
        q[b3] = np.stack([(r[:, 1, 0] - r[:, 0, 1]) / s, (r[:, 0, 2] + r[:, 2, 0]) / s,
                          (r[:, 1, 2] + r[:, 2, 1]) / s, 0.25 * s], axis=1)
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    q[q[:, 0] < 0] *= -1.0
    return q


def M_pose(position, wxyz) -> np.ndarray:
    from ..sensors.gizmo import validate_pose
    T = validate_pose(position, wxyz)
    return T if T is not None else np.eye(4)


class App:
    """Everything on one viser server: sources, robot views, GUI, publisher, file watcher."""

    def __init__(self, server: viser.ViserServer, sources: list[Source], rate: float = 500.0,
                 watch: bool = True):
        if not sources:
            raise ValueError("no robot to show")
        self.server = server
        self.sources = sources
        self.rate = rate
        self.watch = watch
        self.views: list[RobotView] = []
        self.current: Source | None = None
        self.changed = threading.Event()
        self.stop_event = threading.Event()
        self.build_lock = threading.RLock()
        self.notes: list[str] = []
        self.rejected = 0
        self.show_frames = False
        self.show_meshes = True
        self.show_geom = True
        self.reload_error: str | None = None
        self._threads: list[threading.Thread] = []
        self._closed = False
        self._aimed: set[int] = set()  # clients whose camera was aimed at the robots
        self.home_camera: tuple[np.ndarray, np.ndarray] | None = None  # (position, look_at)
        self.camera_R: np.ndarray | None = None  # base_R_camera (OpenGL) of the latest camera
        self.grid = None
        for src in sources:
            if src.path is not None and not src.mtime:
                try:
                    src.mtime = src.path.stat().st_mtime
                except OSError:
                    pass
        self._setup_scene()
        self._setup_gui()
        with progress(self.server, f"Loading {sources[0].label}"):
            self.select(sources[0])
        self._start_threads()
        self.plots.start()

    # -- setup ------------------------------------------------------------------------------
    def _setup_scene(self) -> None:
        sc = self.server.scene
        sc.set_up_direction("+z")
        self.grid = sc.add_grid("/grid", width=2.0, height=2.0, cell_size=0.1, section_size=0.5, plane="xy",
                                position=(0.0, 0.0, 0.0))
        self.server.on_client_connect(self._on_connect)
        self.server.on_client_disconnect(lambda client: self._aimed.discard(client.client_id))

    def _on_connect(self, client) -> None:
        @client.camera.on_update
        def _(cam) -> None:
            try:
                self._camera_to_sensors(cam)
                if client.client_id not in self._aimed:
                    # the client's first camera report: its camera state exists now, so it
                    # can be aimed at the robots (new clients also get server.initial_camera);
                    # a browser answers with its new camera
                    self._aimed.add(client.client_id)
                    self._aim(client)
            except Exception:
                log.debug("camera update", exc_info=True)

    def _frame_views(self) -> None:
        """Size the grid to the robots and aim the cameras at them (3/4 view)."""
        views = list(self.views)
        if not views:
            return
        lo = np.min([np.asarray(v.offset) + v.bounds[0] for v in views], axis=0)
        hi = np.max([np.asarray(v.offset) + v.bounds[1] for v in views], axis=0)
        size = float(np.max(hi - lo)) or 0.1
        cell = M.nice_step(size / 8.0)
        reach = float(np.max(np.abs(np.concatenate([lo[:2], hi[:2]]))))
        width = 5 * cell * np.ceil(max(2.6 * reach, 1.6 * size, 10 * cell) / (5 * cell))
        self.grid = self.server.scene.add_grid(
            "/grid", width=float(width), height=float(width), cell_size=cell, section_size=5 * cell,
            plane="xy", position=(0.0, 0.0, 0.0), shadow_opacity=0.2)
        hull = np.vstack([np.asarray(v.offset) + v.hull for v in views])
        pos, look = M.camera_for_bounds(lo, hi, points=hull)
        self.home_camera = (pos, look)
        ic = self.server.initial_camera
        ic.up = (0.0, 0.0, 1.0)
        ic.position = tuple(float(x) for x in pos)
        ic.look_at = tuple(float(x) for x in look)
        ic.near = float(max(1e-3, 0.01 * size))
        if self.camera_R is None:
            self._set_camera_R(camera_rotation(pos, look))
        for client in list(self.server.get_clients().values()):
            if client.client_id in self._aimed:
                try:
                    self._aim(client)
                except Exception:
                    log.debug("aim camera", exc_info=True)

    def _aim(self, client) -> None:
        if self.home_camera is None:
            return
        pos, look = self.home_camera
        cam = client.camera
        with client.atomic():
            cam.up_direction = (0.0, 0.0, 1.0)
            cam.position = tuple(float(x) for x in pos)
            cam.look_at = tuple(float(x) for x in look)

    def _camera_to_sensors(self, cam) -> None:
        """Give camera-frame serial sensors base_R_camera of the client that last moved its
        camera (OpenGL camera axes: x right, y up, z towards the viewer; viser reports OpenCV
        axes, hence the flip). Robots are placed by translation only, so the world axes are
        every robot's base axes."""
        R_world_cv = M_pose((0, 0, 0), cam.wxyz)[:3, :3]
        self._set_camera_R(R_world_cv @ np.diag([1.0, -1.0, -1.0]))

    def _set_camera_R(self, R_base_gl: np.ndarray) -> None:
        self.camera_R = np.array(R_base_gl, dtype=float)
        for v in list(self.views):
            for s in v.sensors.values():
                fn = getattr(s, "set_camera", None)
                if fn is not None:
                    fn(self.camera_R)

    def _setup_gui(self) -> None:
        g = self.server.gui
        self.gui_picker = g.add_dropdown("Robot", [s.label for s in self.sources],
                                         initial_value=self.sources[0].label)

        @self.gui_picker.on_update
        async def _(event) -> None:
            if event.client_id is None:
                return
            src = next((s for s in self.sources if s.label == event.target.value), None)
            if src is None:  # not one of the options: show the robot that is shown
                if self.current is not None:
                    event.target.value = self.current.label
            elif src is not self.current:
                threading.Thread(target=self._select_with_progress, args=(src,), daemon=True).start()

        self.gui_error = g.add_markdown("", visible=False)
        self.gui_reset = g.add_button("Reset to home")

        @self.gui_reset.on_click
        async def _(event) -> None:
            for v in list(self.views):
                v.engine.reset()
            self.changed.set()

        self.gui_free = g.add_button("free", hint="release every locked joint")

        @self.gui_free.on_click
        async def _(event) -> None:
            for v in list(self.views):
                v.engine.release_lock(None)
                v.engine.set_passive(None, False)
            self.changed.set()

        with g.add_folder("Display"):
            cf = g.add_checkbox("Show frames", self.show_frames)
            cm = g.add_checkbox("Show meshes", self.show_meshes)
            cg = g.add_checkbox("Show generated geometry", self.show_geom)

        @cf.on_update
        async def _(event) -> None:
            self.show_frames = bool(event.target.value)
            self._visibility()

        @cm.on_update
        async def _(event) -> None:
            self.show_meshes = bool(event.target.value)
            self._visibility()

        @cg.on_update
        async def _(event) -> None:
            self.show_geom = bool(event.target.value)
            self._visibility()

        self.robot_folder = g.add_folder("Joints")
        self.constraint_folder = g.add_folder("Constraints")
        self.device_folder = g.add_folder("Devices", visible=False)
        self.plots = PLOTS.Plots(self.server, folder=g.add_folder("Plots"))
        with g.add_folder("Singularity"):  # a gauge a user watches: stays in view
            self.gui_sing_bar = g.add_progress_bar(0.0, color="green")
            self.gui_sing_md = g.add_markdown("")
        diag = PLOTS.diagnostics_folder(self.server)
        with diag:
            self.gui_status_md = g.add_markdown("")
            self.gui_stats_md = g.add_markdown("")
        self.device_gui: list[Any] = []
        self.device_md: dict[tuple[str, int], Any] = {}  # (robot, sensor id) -> status markdown
        self._last_device_update = 0.0
        self.joint_gui: list[Any] = []
        self.constraint_gui: list[Any] = []

    def _visibility(self) -> None:
        for v in list(self.views):
            v.apply_visibility()

    # -- robots -----------------------------------------------------------------------------
    def load(self, src: Source):
        """Parse a source (RaffError propagates)."""
        if src.path is None:
            return src.doc
        from .. import load_raff
        mtime = src.path.stat().st_mtime
        doc = load_raff(src.path)
        src.doc, src.mtime = doc, mtime
        return doc

    def select(self, src: Source) -> None:
        """Show the robots of `src` (parse it if needed); on error keep what is shown."""
        with self.build_lock:
            try:
                doc = src.doc if src.doc is not None else self.load(src)
            except Exception as exc:
                self.show_error(str(exc))
                if self.current is not None:
                    self.gui_picker.value = self.current.label
                return
            self.show_error(None)
            try:
                self._rebuild(doc)
            except Exception as exc:  # e.g. a loop that cannot close: the old robot is kept
                log.warning("cannot show %s: %s", src.label, exc)
                self.show_error(str(exc))
                if self.current is not None and self.gui_picker.value != self.current.label:
                    self.gui_picker.value = self.current.label
                return
            self.current = src
            if self.gui_picker.value != src.label:
                self.gui_picker.value = src.label

    def _select_with_progress(self, src: Source) -> None:
        with progress(self.server, f"Loading {src.label}"):
            self.select(src)

    def _rebuild(self, doc) -> None:
        """Replace the shown robots by those of `doc`. Raises (with the old robots still
        shown) when the file has no robot or a robot cannot be assembled (KinematicsError)."""
        robots = list(doc.robots.values())
        if not robots:
            raise ValueError(f"{doc.source}: no robot in the file")
        from .. import Kinematics
        # place side by side along y, by their extents at home
        placements = []
        y = 0.0
        prev_half = None
        for robot in robots:
            kin = Kinematics(robot)
            poses = kin.forward(np.asarray(kin.home(), dtype=float))
            ext = M.robot_extent(robot, poses)
            pts = np.array([np.asarray(T)[:3, 3] for T in poses.values()] + [np.zeros(3)])
            r = M.geometry_radius(ext) * 4
            ylo, yhi = float(pts[:, 1].min()) - r, float(pts[:, 1].max()) + r
            if prev_half is None:
                off = 0.0
            else:
                off = y - ylo + 0.2 * ext
            placements.append((robot, np.array([0.0, off, 0.0]), ext))
            y = off + yhi
            prev_half = yhi
        if len(placements) > 1:  # centre the row on the origin
            mid = (placements[0][1][1] + placements[-1][1][1]) / 2.0
            placements = [(rb, o - np.array([0.0, mid, 0.0]), e) for rb, o, e in placements]
        # every robot assembled (kin.home() above): only now take the old ones down
        old = self.views
        self.views = []
        for v in old:
            v.close()
            v.remove_nodes()
        self.notes = []
        several = len(placements) > 1
        views = []
        with self.server.atomic():
            for robot, off, ext in placements:
                v = RobotView(self, doc, robot, off, f"{safe_name(robot.name)} " if several else "", ext)
                v.build()
                views.append(v)
        self.views = views
        if self.camera_R is not None:
            self._set_camera_R(self.camera_R)  # the new serial sensors get the latest camera
        self._frame_views()
        self._build_joint_gui()
        self._build_device_gui()
        with progress(self.server, "Preparing the solver", total=len(views)) as prog:
            for k, v in enumerate(views):
                self.rebuild_constraint_gui(v)
                # warm up (compiles the solver kernels on first use) before the thread starts
                prog.update(k, text=v.robot.name)
                v.engine.warmup()  # left out of the engine statistics
                v.singularity()
                v.start()
        self.plots.set_sources({v.robot.name: v.plot_source() for v in views})
        self.server.flush()
        if self.notes:
            self.show_error("\n".join(f"- {n}" for n in self.notes[:10]), title="Warnings")

    def view(self, robot_name: str) -> RobotView:
        for v in self.views:
            if v.name == robot_name or v.robot.name == robot_name:
                return v
        raise KeyError(robot_name)

    def show_error(self, text: str | None, title: str = "Error") -> None:
        if text:
            self.reload_error = text if title == "Error" else self.reload_error
            self.gui_error.content = f"**{title}**\n\n```\n{text}\n```"
            self.gui_error.visible = True
        else:
            self.reload_error = None
            self.gui_error.visible = False
            self.gui_error.content = ""

    # -- GUI: joints and constraints --------------------------------------------------------
    def _build_joint_gui(self) -> None:
        g = self.server.gui
        for h in self.joint_gui:
            try:
                h.remove()
            except Exception:
                pass
        self.joint_gui = []
        with self.robot_folder:
            for v in self.views:
                v.table_md = g.add_markdown("")
                self.joint_gui.append(v.table_md)
                v.sliders = {}
                q = v.engine.q
                for i, jid in enumerate(v.joints):
                    link = v.robot.links[jid]
                    kind = link.joint
                    lo, hi = G.slider_range(kind, link.limits, v.extent)
                    val = min(max(G.to_display(kind, q[i]), lo), hi)
                    step = 0.1 if kind == "prismatic" else 0.5
                    label = f"{v.prefix}joint {jid}"
                    hint = ("motor: locks the joint while the loops solve the rest"
                            if link.actuated else "sets the joint")
                    s = g.add_slider(label, min=lo, max=hi, step=step, initial_value=val, hint=hint)
                    v.sliders[jid] = s
                    self.joint_gui.append(s)
                    self._slider_cb(v, s, jid, kind, bool(link.actuated))

    def _build_device_gui(self) -> None:
        """The "Devices" folder: per serial sensor its status (refreshed at DEVICE_RATE_HZ),
        the motion frame and the two gains (speeds at the device's full scale)."""
        g = self.server.gui
        for h in self.device_gui:
            try:
                h.remove()
            except Exception:
                pass
        self.device_gui, self.device_md = [], {}
        any_sensor = False
        with self.device_folder:
            for v in self.views:
                for sid, sen in sorted(v.sensors.items()):
                    mp = getattr(sen, "mapping", None)
                    if mp is None:
                        continue
                    any_sensor = True
                    label = f"{v.prefix}sensor {sid}"
                    md = g.add_markdown(self._device_text(label, sen))
                    fr = g.add_dropdown(f"{label} frame", ["world", "link", "camera"], initial_value=mp.frame,
                                        hint="frame of the device's motion: robot base, the link, the browser view")
                    tg = g.add_slider(f"{label} translation gain", min=0.0, max=1000.0, step=5.0,
                                      initial_value=round(1000.0 * mp.translation_gain * mp.full_scale[0], 1),
                                      hint="mm/s at full deflection")
                    rg = g.add_slider(f"{label} rotation gain", min=0.0, max=360.0, step=1.0,
                                      initial_value=round(math.degrees(mp.rotation_gain * mp.full_scale[1]), 1),
                                      hint="deg/s at full deflection")
                    self.device_md[(v.name, sid)] = md
                    self.device_gui += [md, fr, tg, rg]
                    self._device_cbs(sen, fr, tg, rg)
        self.device_folder.visible = any_sensor

    def _device_cbs(self, sen, fr, tg, rg) -> None:
        @fr.on_update
        async def _(event) -> None:
            self.set_device_frame(sen, str(event.target.value))
            if event.target.value != sen.mapping.frame:  # not one of the options
                event.target.value = sen.mapping.frame

        @tg.on_update
        async def _(event) -> None:
            val = float(event.target.value)
            if math.isfinite(val) and val >= 0:
                val = min(val, float(tg.max))  # a client may send any float: the slider's range
                sen.mapping.translation_gain = val / 1000.0 / sen.mapping.full_scale[0]

        @rg.on_update
        async def _(event) -> None:
            val = float(event.target.value)
            if math.isfinite(val) and val >= 0:
                val = min(val, float(rg.max))
                sen.mapping.rotation_gain = math.radians(val) / sen.mapping.full_scale[1]

    def set_device_frame(self, sen, frame: str) -> None:
        """Switch a serial sensor's motion frame; "camera" uses the latest client camera."""
        if frame not in ("world", "link", "camera"):
            return
        if frame == "camera" and self.camera_R is not None:
            sen.set_camera(self.camera_R)
        sen.mapping.frame = frame

    @staticmethod
    def _device_text(label: str, sen) -> str:
        info = sen.info() if hasattr(sen, "info") else None
        if info is None:
            return f"**{label}**: {getattr(sen, 'status', '?')}"
        return G.device_markdown(label, info)

    def update_devices(self) -> None:
        """Refresh the serial devices' status texts (only those that changed are sent)."""
        for v in list(self.views):
            for sid, sen in list(v.sensors.items()):
                md = self.device_md.get((v.name, sid))
                if md is None:
                    continue
                text = self._device_text(f"{v.prefix}sensor {sid}", sen)
                if md.content != text:
                    md.content = text

    def _slider_cb(self, v: RobotView, s, jid: int, kind: str, actuated: bool) -> None:
        @s.on_update
        async def _(event) -> None:
            if event.client_id is None:
                return  # our own display update
            try:
                shown = float(event.target.value)
                if not math.isfinite(shown):
                    return
                # a client may send any float: keep to the slider's range (an unlimited joint
                # locked at 1e298 rad could never move again: q + dq == q)
                value = G.from_display(kind, min(max(shown, float(s.min)), float(s.max)))
                v.slider_touched[jid] = time.monotonic()
                if actuated or v.has_loops:
                    # drive the mechanism by this joint: the other constraints follow
                    v.engine.set_passive(None, True)
                    v.engine.set_lock(jid, value)
                else:
                    v.engine.set_joint(jid, value)
                self.changed.set()
            except Exception:
                log.exception("slider joint %s", jid)

    def rebuild_constraint_gui(self, v: RobotView) -> None:
        g = self.server.gui
        with self.build_lock:
            for c in v.constraints.values():
                c.gui = []
            for h in getattr(v, "_stale_gui", []):
                try:
                    h.remove()
                except Exception:
                    pass
            v._stale_gui = []
            with self.constraint_folder:
                for node, c in sorted(v.constraints.items()):
                    dd = g.add_dropdown(f"{v.prefix}constraint {node}", c.options, initial_value=c.choice)
                    rb = g.add_button(f"{v.prefix}remove {node}")
                    c.gui = [dd, rb]
                    v._stale_gui += [dd, rb]
                    self._constraint_cbs(v, node, dd, rb)
                    if c.runtime:  # a clicked gizmo: position goal unless turned into a full pose
                        fp = g.add_checkbox(v.prefix + goals.FULL_POSE_LABEL.format(node=node), c.rotation == 3,
                                            hint="also hold the link's orientation (rotation rings)")
                        v._stale_gui.append(fp)
                        self._full_pose_cb(v, node, fp)

    def _constraint_cbs(self, v: RobotView, node: int, dd, rb) -> None:
        @dd.on_update
        async def _(event) -> None:
            if event.client_id is None:
                return
            value = str(event.target.value)
            v.set_choice(node, value)
            c = v.constraints.get(node)
            if c is not None and c.choice != value:  # not one of the options: show the real one
                event.target.value = c.choice
            self.changed.set()

        @rb.on_click
        async def _(event) -> None:
            threading.Thread(target=v.remove_constraint, args=(node,), daemon=True).start()

    def _full_pose_cb(self, v: RobotView, node: int, fp) -> None:
        @fp.on_update
        async def _(event) -> None:
            if event.client_id is None:
                return
            goals.set_full_pose(v, node, bool(event.target.value))
            self.changed.set()

    def sync_constraint_gui(self, v: RobotView, c: Constraint) -> None:
        if c.gui:
            c.gui[0].value = c.choice

    # -- threads ----------------------------------------------------------------------------
    def _start_threads(self) -> None:
        t = threading.Thread(target=self._publish_loop, name="cinegen-publisher", daemon=True)
        self._threads.append(t)
        self._threads.append(threading.Thread(target=self._gui_loop, name="cinegen-gui", daemon=True))
        if self.watch:
            self._threads.append(threading.Thread(target=self._watch_loop, name="cinegen-watch", daemon=True))
        for t in self._threads:
            t.start()

    def _publish_loop(self) -> None:
        """Publish when q changed: at once when the last publish is more than a display period
        old (a drag update after an idle period), else at the end of that period (continuous
        motion: at most DISPLAY_RATE_HZ batches a second). Nothing else runs in this thread, so a
        GUI refresh never delays a pose. Only batches that sent something count toward the
        rate (the engine's last converging steps move q by less than POSE_EPS: they must not
        push the next real update to the end of a display period)."""
        min_dt = 1.0 / DISPLAY_RATE_HZ
        last = -1e9
        while not self.stop_event.is_set():
            if not self.changed.wait(0.1):
                continue
            if self.stop_event.is_set():
                break
            wait = last + min_dt - time.monotonic()
            if wait > 0:
                self.stop_event.wait(wait)
            self.changed.clear()
            t = time.monotonic()
            try:
                if self.publish_once():
                    last = t  # an empty batch (q moved below POSE_EPS) sends nothing: no slot used
            except Exception:
                last = t
                log.exception("publisher")

    def _gui_loop(self) -> None:
        """The GUI texts (joint table, engine stats, singularity) at GUI_RATE_HZ and the device
        panel at DEVICE_RATE_HZ, in their own thread (off the publisher's path)."""
        last_gui = 0.0
        period = 1.0 / max(GUI_RATE_HZ, DEVICE_RATE_HZ)
        while not self.stop_event.wait(period):
            now = time.monotonic()
            if now - self._last_device_update >= 1.0 / DEVICE_RATE_HZ:
                self._last_device_update = now
                try:
                    self.update_devices()
                except Exception:
                    log.exception("device GUI update")
            if now - last_gui >= 1.0 / GUI_RATE_HZ:
                last_gui = now
                try:
                    self.update_gui()
                except Exception:
                    log.exception("GUI update")

    def publish_once(self) -> int:
        """One batch of the poses that moved, then flush; returns how many nodes were set
        (0: nothing was queued, no flush)."""
        n = 0
        with self.build_lock:
            views = list(self.views)
            with self.server.atomic():
                for v in views:
                    n += v.publish()
        if n:
            self.server.flush()
        return n

    def update_gui(self) -> None:
        now = time.monotonic()
        views = list(self.views)
        status_lines = []
        sing_text = []
        bar_val, bar_col = 0.0, "gray"
        for v in views:
            v.update_warnings(now)
            q = v.engine.q
            locks = v.engine.locks
            rows = [(jid, v.robot.links[jid].joint, q[i], bool(v.robot.links[jid].actuated), jid in locks)
                    for i, jid in enumerate(v.joints)]
            if v.table_md is not None:
                v.table_md.content = (f"**{v.robot.name}**\n\n" if v.prefix else "") + G.joint_table(rows)
            for i, jid in enumerate(v.joints):
                s = v.sliders.get(jid)
                if s is None or now - v.slider_touched.get(jid, -1e9) < 1.0:
                    continue
                kind = v.robot.links[jid].joint
                val = min(max(G.to_display(kind, q[i]), s.min), s.max)
                if not abs(s.value - val) <= 1e-3:  # (a NaN from a client is replaced too)
                    s.value = round(val, 3)
            st = v.engine.stats
            res = v.engine.last_result
            status_lines.append(
                f"{v.prefix}solver **{st.get('status') or '–'}**"
                f" · loop error {G.fmt_mm(_attr(res, 'loop_error_m'))} / {G.fmt_deg(_attr(res, 'loop_error_rad'))}"
                f" · target error {G.fmt_mm(_attr(res, 'target_error_m'))} / {G.fmt_deg(_attr(res, 'target_error_rad'))}"
                f" · iterations {getattr(res, 'iterations', '–')}\n\n{v.prefix}{G.stats_markdown(st)}")
            for sid, sen in sorted(v.sensors.items()):
                status_lines.append(f"{v.prefix}sensor {sid} ({getattr(sen, 'device', '?')} on "
                                    f"{getattr(sen, 'port', '?')}): {getattr(sen, 'status', '?')}")
            smin, manip, node = v.singularity()
            if smin is not None:
                val, col = G.singularity_level(smin, v.sigma_now)
                if not sing_text or val < bar_val:
                    bar_val, bar_col = val, col
                sing_text.append(f"{v.prefix}node {node}: σ_min {smin:.4g} · manipulability {manip:.4g}")
        self.gui_status_md.content = "\n\n".join(status_lines)
        self.gui_stats_md.content = f"rejected client poses: {self.rejected}"
        self.gui_sing_bar.value = float(max(0.0, min(100.0, bar_val)))
        self.gui_sing_bar.color = bar_col
        self.gui_sing_md.content = "\n\n".join(sing_text) or "drag a link to see its task"

    def _watch_loop(self) -> None:
        while not self.stop_event.wait(1.0):
            src = self.current
            if src is None or src.path is None:
                continue
            try:
                mtime = src.path.stat().st_mtime
            except OSError:
                continue
            if mtime == src.mtime:
                continue
            with progress(self.server, f"Reloading {src.label}"):
                self.reload(src)

    def reload(self, src: Source | None = None) -> bool:
        """Re-read a source; on error show it and keep the robot shown. True when rebuilt."""
        src = src or self.current
        if src is None or src.path is None:
            return False
        with self.build_lock:
            try:
                src.mtime = src.path.stat().st_mtime
                from .. import load_raff
                doc = load_raff(src.path)
            except Exception as exc:
                log.warning("reload %s: %s", src.path, exc)
                self.show_error(str(exc))
                return False
            if src is self.current:
                self.show_error(None)
                try:
                    self._rebuild(doc)
                except Exception as exc:  # e.g. a loop that cannot close: the old robot is kept
                    log.warning("reload %s: %s", src.path, exc)
                    self.show_error(str(exc))
                    return False
            src.doc = doc
            return True

    def close(self) -> None:
        """Stop threads and engines, close sensors (idempotent)."""
        if self._closed:
            return
        self._closed = True
        self.stop_event.set()
        self.changed.set()
        self.plots.close()
        for t in self._threads:
            t.join(timeout=3.0)
        for v in self.views:
            v.close()
