"""The recorded robots drawn as the live app draws them, and posed at a time of the recording.

Used by `cinegen replay` (`player.py`, `robots.py`) and `cinegen publish` (`static_page.py`).
`RobotDrawing` is a thin adapter over the live app's `RobotView` (drawing/robot_view.py): the
same meshes, plates, Delta parallelograms, colours, display budget and node names under its
root, moved to a joint vector q. `build_scene` places the recorded robots with the live app's
`place` (geometry/placement.py), lifts each onto the grid as `LiveRobot.build` does and frames
the grid and the camera with the live app's `Camera` (drawing/camera.py); `show_at` poses every
drawing (and the recorded targets) at a time of the recording.
"""

from __future__ import annotations

import numpy as np

from ...geometry import meshes
from ..drawing.camera import Camera
from ..drawing.robot_view import RobotView

#: Opacity of the recorded measured robot (`/robots/<robot>_measured`).
MEASURED_OPACITY = 0.35
#: Colour of the recorded targets (small spheres under `<root>/targets/<node>`).
TARGET_COLOR = (60, 200, 90)


def sample_index(t: np.ndarray, time: float) -> int:
    """The last sample at or before `time` (0 before the first)."""
    return max(0, int(np.searchsorted(t, time, side="right")) - 1)


class RobotDrawing:
    """One robot under `root`, drawn by a `RobotView` at home and moved by `set_q`.

    `radius` sizes the generated geometry (the live robot's `geometry_radius(extent)`, from its
    placement); `position` is the root frame's position (world, m); `opacity` < 1 draws a
    translucent copy (a measured robot). Frame axes are hidden, graphics files and generated
    geometry shown where a node has no file, as the live app shows them at start."""

    def __init__(self, server, robot, root: str, position=(0.0, 0.0, 0.0), opacity: float = 1.0,
                 kin=None, radius: float | None = None, extent: float | None = None):
        from ...kinematics.tree import Kinematics

        self.server = server
        self.robot = robot
        self.root = root
        self.kin = kin if kin is not None else Kinematics(robot)
        self.home = self.kin.home()
        poses = self.kin.forward(self.home)
        self.extent = float(extent) if extent is not None else meshes.robot_extent(robot, poses)
        self.radius = float(radius) if radius is not None else meshes.geometry_radius(self.extent)
        self.view = RobotView(server, robot, root, self.radius, position=position, opacity=opacity)
        self.view.build(poses)
        self.view.apply_visibility(show_frames=False, show_meshes=True, show_geom=True)
        self.index = {name: c for c, name in enumerate(robot.node(j).joint_name for j in self.kin.joints)}
        self._last_q: np.ndarray | None = None

    # what the timeline, the robot link and the tests read
    @property
    def handles(self) -> dict:
        """{node id: its frame handle} (`<root>/base`, `<root>/links/<id>`)."""
        return self.view.node_handles

    @property
    def root_handle(self):
        return self.view.root_handle

    @property
    def offset(self) -> np.ndarray:
        """The root frame's position (world, m): the placement, lifted onto the grid."""
        return self.view.position

    @property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        return self.view.bounds

    @property
    def hull(self) -> np.ndarray:
        return self.view.hull

    @property
    def drawn(self) -> dict[int, list]:
        """{node id: the mesh handles shown}: its graphics files and Visuals, else its generated geometry."""
        v = self.view
        return {nid: list(v.mesh_nodes.get(nid) or v.geom_nodes.get(nid) or [])
                for nid in v.node_handles}

    def lift_onto_grid(self) -> float:
        """Raise the root so the home geometry stands on z = 0 (as the live robot is); return the lift (m)."""
        lift = max(0.0, -float(self.view.bounds[0][2]))
        if lift > 0.0:
            self.view.move_root(self.view.position + np.array([0.0, 0.0, lift]))
        return lift

    def q_from(self, names, values) -> np.ndarray:
        """A full joint vector from recorded (names, values); joints not recorded stay at home."""
        q = self.home.copy()
        for n, v in zip(names, values):
            c = self.index.get(n)
            if c is not None and np.isfinite(v):
                q[c] = v
        return q

    def set_q(self, q) -> None:
        """Move the links (and parallelogram bars) to q; an unchanged q sends nothing (idle
        stretches stay small in .viser), a node that did not move is not sent either."""
        q = self.kin.clip(q)
        if self._last_q is not None and np.array_equal(q, self._last_q):
            return
        self._last_q = q.copy()
        self.view.publish(self.kin.forward(q))


def build_scene(server, rec) -> tuple[list[tuple[str, RobotDrawing, RobotDrawing | None]], tuple]:
    """Draw every recorded robot (commanded, and measured as a translucent copy) as the live
    app draws it: placed side by side by `place`, each lifted onto the grid, the grid and the
    camera framed by `Camera`. Returns the drawings and the (camera position, look-at)."""
    from ...geometry.placement import place
    from ...record.channels import topic_part

    robots = []
    for name in rec.robots:
        doc = rec.load_document(name)
        robots.append(doc.robots.get(name) or next(iter(doc.robots.values())))
    placements = place(robots)
    camera = Camera(server, sensors=lambda: ())
    camera.setup()
    drawings = []
    for name, p in zip(rec.robots, placements):
        root = f"/robots/{topic_part(name)}"
        cmd = RobotDrawing(server, p.robot, root, position=p.offset, radius=meshes.geometry_radius(p.extent),
                           extent=p.extent)
        cmd.lift_onto_grid()
        ghost = None
        if rec.series(name, "measured") is not None:
            ghost = RobotDrawing(server, p.robot, f"{root}_measured", position=cmd.offset,
                                 opacity=MEASURED_OPACITY, kin=cmd.kin, radius=cmd.radius, extent=cmd.extent)
        drawings.append((name, cmd, ghost))
    camera.frame([cmd for _, cmd, _ in drawings])
    return drawings, camera.home_camera


def show_at(rec, drawings, time_s: float, targets: dict | None = None) -> None:
    """Put every drawing in its recorded pose at `time_s` (seconds on the recording's clock);
    with `targets` (a dict kept by the caller), also the recorded targets as small spheres."""
    from ...record.channels import pose_matrix

    for name, cmd, ghost in drawings:
        if targets is not None:
            tg = rec.targets(name)
            k = int(np.searchsorted([t for t, _ in tg], time_s, side="right")) - 1
            for item in (tg[k][1]["targets"] if k >= 0 else []):
                key = (name, int(item["node"]))
                h = targets.get(key)
                if h is None:
                    import trimesh
                    ball = trimesh.creation.icosphere(subdivisions=2, radius=0.02 * cmd.extent)
                    h = targets[key] = cmd.server.scene.add_mesh_simple(
                        f"{cmd.root}/targets/{key[1]}", ball.vertices, ball.faces, color=TARGET_COLOR)
                h.position = tuple(float(x) for x in pose_matrix(item["pose"])[:3, 3])
        for kind, d in (("commanded", cmd), ("measured", ghost)):
            s = rec.series(name, kind)
            if d is None or s is None or not len(s):
                continue
            k = sample_index(s.t, time_s)
            d.set_q(d.q_from(s.names, s.position[k]))
