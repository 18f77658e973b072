"""A robot's sensor constraints: their gizmos, the sensor each is driven by, and the gizmo and click callbacks.

    /robots/<robot>/gizmos/<id>         transform controls driving node <id> (robot base frame)
        .../status                      small sphere: green ok, orange limited, red unreachable

Every client event ("gizmo" drags, "click"s on links) goes through
`ConstraintSet.allow(client_id, action, node)` first (the app wires it to `App.allow`, where a
permission check such as operator roles goes); a denied gizmo drag is put back.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Callable, Protocol

import numpy as np

from ..rotations import matrix_to_quat_wxyz
from ..sensors.gizmo import GizmoSensor, validate_pose
from . import goals
from ..geometry import meshes
from .drawing.publisher import PoseMemo
from .status import STATUS_COLORS

if TYPE_CHECKING:
    import viser

    from ..engine import Engine
    from ..model import Document, Robot
    from .drawing.robot_view import RobotView

log = logging.getLogger(__name__)

#: Dropdown entries: "gizmo", "sensor <id> (<device>)" for each serial sensor, "free".
GIZMO, FREE = "gizmo", "free"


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
    handle: viser.TransformControlsHandle | None = None
    marker: viser.MeshHandle | None = None  # status sphere
    dragging: set = field(default_factory=set)  # client ids dragging it
    warn_since: float | None = None
    level: str = "ok"
    last_pose: np.ndarray | None = None  # last accepted gizmo pose (restored on rejection)
    gui: list[viser.GuiDropdownHandle | viser.GuiButtonHandle] = field(default_factory=list)  # dropdown, remove button


def pose_of(position, wxyz) -> np.ndarray:
    """4x4 of a client's (position, wxyz); identity when it is not acceptable."""
    T = validate_pose(position, wxyz)
    return T if T is not None else np.eye(4)


class GizmoRobot(Protocol):
    """A live robot as its constraint set sees it (`live.LiveRobot`, which imports this module)."""

    root: str  # its scene node: the gizmos go under <root>/gizmos
    server: viser.ViserServer
    doc: Document  # the file: its sensors
    robot: Robot
    extent: float  # m: the gizmos' scale
    view: RobotView  # node handles, radius, tint
    engine: Engine
    sensors: dict[int, Any]  # the open serial sensors by id
    recorder: Any  # the session recorder (None until a recording attaches it)
    changed: threading.Event


class ConstraintSet(Mapping):
    """The constraints of one live robot, a mapping node -> Constraint; thread-safe (`lock`)."""

    def __init__(self, robot: GizmoRobot):
        self.robot = robot
        self.by_node: dict[int, Constraint] = {}
        self.lock = threading.RLock()
        self.dragged: int | None = None  # node whose task the singularity panel shows
        self.gizmo_poses = PoseMemo()
        #: permission check of every client event: (client id, action, node) -> allowed
        self.allow: Callable[[int | None, str, int], bool] = lambda client_id, action, node: True
        #: called after the set changed (the GUI rebuilds its constraint rows)
        self.on_change: Callable[[], None] = lambda: None
        #: called after a constraint's choice changed on the server side
        self.on_choice: Callable[[Constraint], None] = lambda c: None
        #: called when a client starts dragging a gizmo (before it moves: the undo history)
        self.on_drag_start: Callable[[Constraint], None] = lambda c: None
        #: (constraint, client pose 4x4, drag phase) -> the pose pushed to its gizmo sensor (snapping)
        self.pose_filter: Callable[[Constraint, np.ndarray, str], np.ndarray] | None = None
        #: (constraint, node pose 4x4) -> the pose its gizmo is shown at (a world-frame gizmo)
        self.display_pose: Callable[[Constraint, np.ndarray], np.ndarray] | None = None
        #: called for every client pose rejected (non-finite, too far, zero quaternion)
        self.on_reject: Callable[[], None] = lambda: None

    def __getitem__(self, node: int) -> Constraint:
        return self.by_node[node]

    def __iter__(self) -> Iterator[int]:
        return iter(list(self.by_node))

    def __len__(self) -> int:
        return len(self.by_node)

    def gizmo_name(self, node: int) -> str:
        return f"{self.robot.root}/gizmos/{node}"

    def _sensor_label(self, sid: int) -> str:
        spec = self.robot.doc.sensors.get(sid)
        dev = spec.device if spec else "?"
        return f"sensor {sid} ({dev})"

    # -- the set ----------------------------------------------------------------------------
    def build_declared(self) -> None:
        """A constraint (and gizmo) for every sensor constraint of the file."""
        for c in self.robot.robot.sensor_constraints:
            if c.node == 0 or c.node in self.by_node or c.node not in self.robot.view.node_handles:
                continue
            self.add(c.node, tuple(c.sensors), runtime=False)

    def add(self, node: int, sensors: tuple[int, ...] = (), runtime: bool = True) -> Constraint:
        """Give `node` a gizmo and a constraint entry. Declared constraints start on their
        first non-zero sensor; a clicked link starts on its gizmo."""
        doc = self.robot.doc
        with self.lock:
            if node in self.by_node:
                return self.by_node[node]
            gizmo_specs = [doc.sensors[s] for s in sensors if s in doc.sensors
                           and doc.sensors[s].device == "gizmo"]
            if gizmo_specs:
                t, r, gid = gizmo_specs[0].translation, gizmo_specs[0].rotation, gizmo_specs[0].id
            else:
                (t, r), gid = goals.CLICK_DOF, 0  # a clicked link: a position goal
            if t == 0 and r == 0:
                t = 3
            options = [GIZMO]
            for s in sensors:
                if s != 0 and s in doc.sensors and doc.sensors[s].device != "gizmo":
                    options.append(self._sensor_label(s))
            options.append(FREE)
            first = next((s for s in sensors if s != 0), None)
            if runtime:
                choice = GIZMO
            elif first is None:
                choice = FREE
            elif doc.sensors.get(first) is not None and doc.sensors[first].device != "gizmo":
                choice = self._sensor_label(first)
            else:
                choice = GIZMO
            c = Constraint(node=node, options=options, choice=choice, runtime=runtime,
                           gizmo_sensor=GizmoSensor(gid, t, r, name=f"gizmo {node}"),
                           translation=t, rotation=r)
            self.by_node[node] = c
            self._make_gizmo(c)
            self._apply_choice(c)
        self._record_event("constraint_added", c)
        self.on_change()
        return c

    def remove(self, node: int) -> None:
        with self.lock:
            c = self.by_node.pop(node, None)
            if c is None:
                return
            self.robot.engine.detach(node)
            if c.level != "ok":  # no constraint, no warning: the link takes its own colour again
                self.robot.view.tint(node, None)
            for h in (c.marker, c.handle):
                try:
                    if h is not None:
                        h.remove()
                except Exception:
                    pass
            if self.dragged == node:
                self.dragged = None
        self._record_event("constraint_removed", c)
        self.on_change()

    def set_choice(self, node: int, choice: str) -> None:
        with self.lock:
            c = self.by_node.get(node)
            if c is None or choice not in c.options:
                return
            c.choice = choice
            self._apply_choice(c)

    def _apply_choice(self, c: Constraint) -> None:
        engine = self.robot.engine
        if c.choice == FREE:
            engine.detach(c.node)
        elif c.choice == GIZMO:
            engine.attach(c.node, c.gizmo_sensor, c.translation, c.rotation)
        else:
            sid = int(c.choice.split()[1])
            s = self.robot.sensors.get(sid)
            spec = self.robot.doc.sensors.get(sid)
            if s is None or spec is None:
                engine.detach(c.node)  # the device is not available: the node is free
            else:
                engine.attach(c.node, s, spec.translation, spec.rotation)

    # -- gizmos -----------------------------------------------------------------------------
    def _make_gizmo(self, c: Constraint) -> None:
        sc = self.robot.server.scene
        pose = self.robot.engine.poses()[c.node]
        name = self.gizmo_name(c.node)
        h = sc.add_transform_controls(
            name, scale=max(0.05, 0.22 * self.robot.extent), line_width=3.0,
            disable_rotations=(c.rotation == 0), depth_test=False, opacity=0.9,
            position=tuple(pose[:3, 3]), wxyz=tuple(matrix_to_quat_wxyz(pose[:3, :3])))
        c.handle = h
        c.last_pose = pose.copy()
        self.gizmo_poses.remember(name, pose)
        m = meshes.capsule_between([0, 0, 0], [0, 0, 1e-4], 0.6 * self.robot.view.radius)
        c.marker = sc.add_mesh_simple(f"{name}/status", m.vertices, m.faces, color=STATUS_COLORS["ok"])

        @h.on_update
        async def _(event) -> None:  # async: runs in the event loop, phase order preserved
            try:
                self.on_gizmo(c, event)
            except Exception:
                log.exception("gizmo %s", c.node)

    def on_gizmo(self, c: Constraint, event) -> None:
        with self.lock:  # not interleaved with remove (another thread)
            if self.by_node.get(c.node) is not c:
                # a late update of a removed gizmo (viser still delivers the drag in flight):
                # re-attaching would leave a target nobody can see or remove
                c.dragging.discard(event.client_id)
                return
            if not self.allow(event.client_id, "gizmo", c.node):
                self._restore(c, event.target)
                return
            self._on_gizmo(c, event)

    def _restore(self, c: Constraint, h) -> None:
        """Put the gizmo back on its last accepted pose (on the server, so for every client)."""
        lp = c.last_pose if c.last_pose is not None else self.robot.engine.poses()[c.node]
        h.position = tuple(lp[:3, 3])
        h.wxyz = tuple(matrix_to_quat_wxyz(lp[:3, :3]))

    def _on_gizmo(self, c: Constraint, event) -> None:  # caller holds self.lock
        h = event.target
        phase = getattr(event, "phase", "update")
        cid = event.client_id
        engine = self.robot.engine
        if phase == "start":
            try:
                self.on_drag_start(c)
            except Exception:
                log.exception("drag start %s", c.node)
            c.dragging.add(cid)
            c.gizmo_sensor.dragging = True  # the engine gives a dragged target the level below the pins
            self.dragged = c.node
            if c.choice != GIZMO:  # grabbing the gizmo means "move this": drive it by the gizmo
                c.choice = GIZMO
                self._apply_choice(c)
                self.on_choice(c)
        pos, wxyz = h.position, h.wxyz
        if self.pose_filter is not None:
            T = validate_pose(pos, wxyz)
            if T is not None:
                T = self.pose_filter(c, T, phase)
                pos, wxyz = tuple(T[:3, 3]), tuple(matrix_to_quat_wxyz(T[:3, :3]))
        ok = c.gizmo_sensor.push_pose(pos, wxyz)
        if ok:
            c.last_pose = pose_of(pos, wxyz)
            rec = self.robot.recorder
            if rec is not None and rec.recording:
                rec.on_reading(self.robot.robot.name, f"gizmo{c.node}", {"node": c.node, "pose": c.last_pose})
            if c.node not in engine.attachments():
                c.choice = GIZMO
                self._apply_choice(c)
                c.gizmo_sensor.push_pose(pos, wxyz)
            engine.wake()  # solve the new pose now, not at the engine's next deadline
        else:
            self.on_reject()
            self._restore(c, h)
        if phase == "end":
            c.dragging.discard(cid)
            c.gizmo_sensor.dragging = bool(c.dragging)
            # snap: the publisher moves a released gizmo onto its link's actual pose
            self.gizmo_poses.forget(self.gizmo_name(c.node))
            self.robot.changed.set()
        # (no wake-up on updates: the engine wakes the publisher when q changes, and an
        # early empty publish would delay the real one by a display frame)

    def _record_event(self, kind: str, c: Constraint) -> None:
        rec = self.robot.recorder
        if rec is not None and rec.recording:
            rec.event(kind, robot=self.robot.robot.name, node=c.node, sensor=c.choice)

    def on_link_click(self, nid: int, client_id: int | None = None) -> None:
        """A click on link `nid`: give it a gizmo (if it has none) and show its task."""
        if not self.allow(client_id, "click", nid):
            return
        if nid not in self.by_node:
            self.add(nid, (), runtime=True)
        self.dragged = nid

    def publish(self, poses: dict[int, np.ndarray], quat=None) -> int:
        """Move the gizmos nobody drags onto their nodes (what moved); returns how many.
        `quat(poses, node)`, when given, supplies the node's quaternion (already computed)."""
        with self.lock:
            cons = list(self.by_node.values())
        n = 0
        for c in cons:
            if c.dragging or c.handle is None:
                continue
            T = poses.get(c.node)
            if T is not None:
                q = None if quat is None else quat(poses, c.node)
                if self.display_pose is not None:
                    T2 = self.display_pose(c, T)
                    if T2 is not T:
                        T, q = T2, None
                n += self.gizmo_poses.set_pose(self.gizmo_name(c.node), c.handle, T, q)
        return n
