"""A robot's collision display: translucent shapes on demand, the closest pair with its distance, links tinted at the margin.

    view = CollisionView(live_robot)       # the solver's CollisionModel of the robot
    view.build(); app.publisher.add_source(view.publish)

Scene nodes (under the robot's placement frame, base-frame poses):

    /robots/<robot>/collision/<node>          frame following node <node> (posed every batch)
    /robots/<robot>/collision/<node>/<k>      its k-th capsule / sphere, translucent
    /robots/<robot>/collision/closest         the closest pair's witness points as a line
    /robots/<robot>/collision/closest/label   its distance in mm (shown under the influence distance)

`publish()` runs in the publisher's batch (inside `server.atomic()`): the shape frames follow
their nodes (`NodePoses`: only what moved), the closest line comes from the latest solver
result's `collision` report (`collision.avoid.CollisionReport`).
"""

from __future__ import annotations

import logging
from typing import TYPE_CHECKING

import numpy as np
import trimesh
import viser

from ...rotations import matrix_to_quat_wxyz
from ...geometry import meshes
from .publisher import NodePoses

if TYPE_CHECKING:
    from .host import DrawnRobot

log = logging.getLogger(__name__)

#: Colour and opacity of the collision shapes.
SHAPE_COLOR = (80, 170, 255)
SHAPE_OPACITY = 0.3
#: The closest pair's line: under the influence distance, and at the margin.
LINE_COLOR = (255, 200, 0)
#: A pair within this much of the margin counts as at the margin (tint), m.
AT_MARGIN_SLACK = 0.001


def remove_quietly(handles) -> None:
    """Remove scene handles; those already gone with their robot's subtree are skipped."""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # viser warns about nodes removed with a parent
        for h in handles:
            try:
                h.remove()
            except Exception:
                pass


def segment_mesh(p1, p2, radius: float) -> trimesh.Trimesh:
    """A capsule (or a sphere when p1 == p2) around the segment p1-p2 (trimesh)."""
    p1, p2 = np.asarray(p1, dtype=float), np.asarray(p2, dtype=float)
    axis = p2 - p1
    length = float(np.linalg.norm(axis))
    if length < 1e-9:
        mesh = trimesh.creation.icosphere(subdivisions=2, radius=radius)
        mesh.apply_translation(p1)
        return mesh
    mesh = trimesh.creation.capsule(height=length, radius=radius, count=[16, 8])
    T = trimesh.geometry.align_vectors([0.0, 0.0, 1.0], axis / length)
    T[:3, 3] = 0.5 * (p1 + p2)
    mesh.apply_transform(T)
    return mesh


class CollisionView:
    """The collision nodes of one live robot (see the module)."""

    def __init__(self, robot: DrawnRobot):
        self.r = robot  # the live robot
        self.server = robot.server
        self.root = f"{robot.root}/collision"
        from ...collision.limit import collision_model
        self.model = collision_model(robot.engine.solver)
        self.show_shapes = False
        self.influence = float(robot.engine.solver.options.collision_influence_m)
        self.margin = float(robot.engine.solver.options.collision_margin_m)
        self.frames = NodePoses()
        self.handles: list[viser.SceneNodeHandle] = []
        self.line: viser.LineSegmentsHandle | None = None
        self.label: viser.LabelHandle | None = None
        self.tinted: set[int] = set()
        self._last: tuple | None = None

    def build(self) -> None:
        sc = self.server.scene
        poses = self.r.engine.poses()
        self.handles.append(sc.add_frame(self.root, show_axes=False))
        nodes = {}
        for nid, shapes in sorted(self.model.shapes.items()):
            name = f"{self.root}/{nid}"
            T = poses.get(nid, np.eye(4))
            h = sc.add_frame(name, show_axes=False, position=tuple(T[:3, 3]),
                             wxyz=tuple(matrix_to_quat_wxyz(T[:3, :3])), visible=self.show_shapes)
            nodes[nid] = (name, h)
            self.handles.append(h)
            for k, s in enumerate(shapes):
                mesh = segment_mesh(s.p1, s.p2 if s.kind == "capsule" else s.p1, s.radius)
                self.handles.append(sc.add_mesh_simple(f"{name}/{k}", mesh.vertices, mesh.faces,
                                                       color=SHAPE_COLOR, opacity=SHAPE_OPACITY,
                                                       cast_shadow=False, receive_shadow=False))
        self.frames.track(nodes, poses)
        self.line = sc.add_line_segments(f"{self.root}/closest", np.zeros((1, 2, 3)), LINE_COLOR,
                                         thickness=0.003, visible=False)
        self.label = sc.add_label(f"{self.root}/closest/label", "", visible=False)
        self.handles += [self.line, self.label]

    def set_visible(self, show: bool) -> None:
        self.show_shapes = bool(show)
        for h in self.frames.handles:
            h.visible = self.show_shapes

    def set_distances(self, margin: float, influence: float) -> None:
        self.margin, self.influence = float(margin), float(influence)
        self._last = None

    def publish(self) -> int:
        """Inside the publisher's batch: the shape frames, the closest line, the margin tint."""
        n = 0
        if self.show_shapes:
            n += self.frames.publish(self.r.engine.poses())
        rep = getattr(self.r.engine.last_result, "collision", None)
        if rep is None or rep.pair is None:
            show = False
            key = None
        else:
            show = rep.distance < self.influence and bool(np.any(rep.witness_a) or np.any(rep.witness_b))
            key = (show, round(rep.distance, 5), rep.pair)
        if key == self._last:
            return n
        self._last = key
        if show:
            self.line.points = np.stack([rep.witness_a, rep.witness_b])[None]
            mid = 0.5 * (rep.witness_a + rep.witness_b)
            self.label.position = tuple(float(x) for x in mid)
            self.label.text = f"{rep.distance * 1000:.1f} mm"
        self.line.visible = show
        self.label.visible = show
        at = set()
        if rep is not None and rep.pair is not None and rep.distance <= self.margin + AT_MARGIN_SLACK:
            at = {x for x in rep.pair if x >= 0}
        for nid in self.tinted - at:
            self.r.view.tint(nid, None)
        for nid in at - self.tinted:
            self.r.view.tint(nid, meshes.ERROR_COLOR)
        self.tinted = at
        return n + 2

    def remove(self) -> None:
        remove_quietly(reversed(self.handles))
        self.handles.clear()
