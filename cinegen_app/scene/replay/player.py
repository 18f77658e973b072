"""`cinegen replay FILE.mcap [--port 8080]`: a recorded session in the browser with a timeline.

The robots are rebuilt from the texts and graphics files attached to the recording (not from
what is on disk now; `package://` meshes of other packages through `--package-path`). The commanded robot is drawn solid, the measured one (when recorded)
as a translucent ghost, the targets as small spheres; the GUI has Play / Pause, a speed
slider (0.1x to 10x), a time slider to scrub and the events up to the current time.
With `--driver sim|zenoh` the replayed commanded joints also go to a robot through the robot
link (`replay_robot.py`: Enable motion, Stop, the measured robot as a ghost).

`RobotDrawing` (also used by `cinegen publish`) draws one robot with the scene's geometry
functions (`meshes.py`) under a root node and moves its links for a joint vector.
"""

from __future__ import annotations

import logging
import threading
import time

import numpy as np

from ...geometry import meshes as M
from ..drawing.robot_view import display_budget
from ...geometry.visuals import node_parts

log = logging.getLogger(__name__)

SPEED_MIN, SPEED_MAX = 0.1, 10.0
PLAYBACK_RATE_HZ = 30.0


def _wxyz(R: np.ndarray) -> tuple:
    from scipy.spatial.transform import Rotation
    x, y, z, w = Rotation.from_matrix(np.asarray(R, dtype=float)).as_quat()
    return (float(w), float(x), float(y), float(z))


class RobotDrawing:
    """One robot under `root`: a frame per node with its graphics files or generated geometry."""

    def __init__(self, server, robot, root: str, offset=(0.0, 0.0, 0.0), opacity: float | None = None,
                 kin=None):
        from ...kinematics.tree import Kinematics

        self.server = server
        self.robot = robot
        self.root = root
        self.kin = kin if kin is not None else Kinematics(robot)
        self.home = self.kin.home()
        poses = self.kin.forward(self.home)
        self.extent = M.robot_extent(robot, poses)
        radius = M.geometry_radius(self.extent)
        sc = server.scene
        self.root_handle = sc.add_frame(root, show_axes=False, position=tuple(float(x) for x in offset))
        self.handles: dict[int, object] = {}
        self.drawn: dict[int, list] = {}  # the mesh handles of each node (files, visuals, generated)
        pts = []
        files = sum(1 for nid in self.kin.nodes for v in getattr(robot.node(nid), "visuals", ()) if v.kind == "mesh")
        budget = display_budget(files)
        for k, nid in enumerate(self.kin.nodes):
            node = robot.node(nid)
            T = poses[nid]
            name = f"{root}/base" if nid == 0 else f"{root}/links/{nid}"
            self.handles[nid] = sc.add_frame(name, show_axes=False, position=tuple(T[:3, 3]), wxyz=_wxyz(T[:3, :3]))
            color = M.BASE_COLOR if nid == 0 else M.link_color(k - 1, getattr(node, "color", None))
            extra = {} if opacity is None else {"opacity": float(opacity)}
            drawn = False
            for i, fn in enumerate(getattr(node, "filenames", []) or []):
                try:
                    mesh = M.load_mesh(fn, getattr(node, "mesh_scale", 0.001))
                except Exception as exc:
                    log.warning("%s node %s: cannot load %s: %s", robot.name, nid, fn, exc)
                    continue
                self.drawn.setdefault(nid, []).append(
                    sc.add_mesh_simple(f"{name}/mesh/{i}", mesh.vertices, mesh.faces, color=color, **extra))
                pts.append(M.transform_points(T, mesh.vertices))
                drawn = True
            for i, part in enumerate(node_parts(node, budget)):  # URDF <visual> meshes and primitives
                pc = part.color if part.color is not None else color
                op = part.opacity * (1.0 if opacity is None else float(opacity))
                if part.textured and op >= 1.0:  # its own texture or colours, as in the live scene
                    h = sc.add_mesh_trimesh(f"{name}/visual/{i}", part.mesh)
                else:
                    h = sc.add_mesh_simple(f"{name}/visual/{i}", part.mesh.vertices, part.mesh.faces, color=pc,
                                           **({} if op >= 1.0 else {"opacity": op}))
                self.drawn.setdefault(nid, []).append(h)
                pts.append(M.transform_points(T, part.mesh.vertices))
                drawn = True
            if not drawn and getattr(node, "draw_generated", True):  # not for a URDF link without <visual>
                geom = M.generated_geometry(robot, nid, radius)
                for part, col in (("joint", M.darker(color, 0.55) if nid else color), ("body", color),
                                  ("rail", (170, 175, 185))):
                    g = geom[part]
                    if g is not None:
                        self.drawn.setdefault(nid, []).append(
                            sc.add_mesh_simple(f"{name}/geom/{part}", g.vertices, g.faces, color=col, **extra))
                        pts.append(M.transform_points(T, g.vertices))
        P = np.vstack(pts) if pts else np.zeros((1, 3))
        self.bounds = (P.min(axis=0), P.max(axis=0))
        self.hull = M.hull_points(P)
        self.index = {name: c for c, name in enumerate(robot.node(j).joint_name for j in self.kin.joints)}
        self._last_q: np.ndarray | None = None

    def lift_onto_grid(self) -> float:
        """Raise the robot so its home geometry stands on z = 0; return the lift (m)."""
        lift = max(0.0, -float(self.bounds[0][2]))
        p = np.array(self.root_handle.position, dtype=float) + [0.0, 0.0, lift]
        self.root_handle.position = tuple(float(x) for x in p)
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
        """Move the links to q; an unchanged q sends nothing (idle stretches stay small in .viser)."""
        q = self.kin.clip(q)
        if self._last_q is not None and np.array_equal(q, self._last_q):
            return
        self._last_q = q.copy()
        poses = self.kin.forward(q)
        for nid, h in self.handles.items():
            T = poses[nid]
            h.position = tuple(float(x) for x in T[:3, 3])
            h.wxyz = _wxyz(T[:3, :3])


def sample_index(t: np.ndarray, time: float) -> int:
    """The last sample at or before `time` (0 before the first)."""
    return max(0, int(np.searchsorted(t, time, side="right")) - 1)


def build_scene(server, rec) -> tuple[list[tuple[str, RobotDrawing, RobotDrawing | None]], tuple]:
    """Draw every recorded robot (commanded, and measured as a ghost); return the drawings and
    the (camera position, look-at) that frames them."""
    from ...record.channels import topic_part

    server.scene.set_up_direction("+z")
    drawings = []
    y = 0.0
    for name in rec.robots:
        doc = rec.load_document(name)
        robot = doc.robots.get(name) or next(iter(doc.robots.values()))
        cmd = RobotDrawing(server, robot, f"/robots/{topic_part(name)}", offset=(0.0, y, 0.0))
        lift = cmd.lift_onto_grid()
        ghost = None
        if rec.series(name, "measured") is not None:
            ghost = RobotDrawing(server, robot, f"/robots/{topic_part(name)}_measured", offset=(0.0, y, lift),
                                 opacity=0.35, kin=cmd.kin)
        drawings.append((name, cmd, ghost))
        y += 1.3 * cmd.extent
    lo = np.min([np.array(d.root_handle.position) + d.bounds[0] for _, d, _ in drawings], axis=0)
    hi = np.max([np.array(d.root_handle.position) + d.bounds[1] for _, d, _ in drawings], axis=0)
    size = float(np.max(hi - lo)) or 0.1
    cell = M.nice_step(size / 8.0)
    server.scene.add_grid("/grid", width=float(10 * cell * 2), height=float(10 * cell * 2), cell_size=cell,
                          section_size=5 * cell, plane="xy")
    hull = np.vstack([np.array(d.root_handle.position) + d.hull for _, d, _ in drawings])
    cam = M.camera_for_bounds(lo, hi, points=hull, panel=0.0, margin=1.5)
    ic = server.initial_camera
    ic.up = (0.0, 0.0, 1.0)
    ic.position = tuple(float(x) for x in cam[0])
    ic.look_at = tuple(float(x) for x in cam[1])
    return drawings, cam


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
                        f"{cmd.root}/targets/{key[1]}", ball.vertices, ball.faces, color=(60, 200, 90))
                h.position = tuple(float(x) for x in pose_matrix(item["pose"])[:3, 3])
        for kind, d in (("commanded", cmd), ("measured", ghost)):
            s = rec.series(name, kind)
            if d is None or s is None or not len(s):
                continue
            k = sample_index(s.t, time_s)
            d.set_q(d.q_from(s.names, s.position[k]))


class Replay:
    """The timeline GUI and its playback thread."""

    def __init__(self, server, rec, args=None):
        self.server, self.rec = server, rec
        self.drawings, _ = build_scene(server, rec)
        self.robots: list = []  # ReplayRobot per recorded robot with --driver
        self.panel = None
        self.t0, self.t1 = rec.start, max(rec.end, rec.start + 1e-3)
        self.now = self.t0
        self.playing = False
        self.speed = 1.0
        self.target_handles: dict = {}
        self._stop = threading.Event()
        g = server.gui
        self.play = g.add_button("Play")
        self.pause = g.add_button("Pause")
        self.speed_slider = g.add_slider("Speed (x)", min=SPEED_MIN, max=SPEED_MAX, step=0.1, initial_value=1.0)
        self.time_slider = g.add_slider("Time (s)", min=0.0, max=round(self.t1 - self.t0, 3), step=0.001,
                                        initial_value=0.0)
        self.events_md = g.add_markdown("")
        self.telemetry_md = g.add_markdown("")  # the recorded telemetry at the replay time (replay_telemetry.py)
        self._setting = False
        if args is not None and getattr(args, "driver", None):
            self._robot_links(args)

        @self.play.on_click
        def _(_e) -> None:
            if self.now >= self.t1:
                self.now = self.t0
            self.playing = True

        @self.pause.on_click
        def _(_e) -> None:
            self.playing = False

        @self.speed_slider.on_update
        def _(_e) -> None:
            self.speed = float(np.clip(self.speed_slider.value, SPEED_MIN, SPEED_MAX))

        @self.time_slider.on_update
        def _(_e) -> None:
            if not self._setting:  # the operator scrubbed
                self.seek(float(self.time_slider.value))

        self.show()
        self.thread = threading.Thread(target=self._loop, name="cinegen-replay", daemon=True)
        self.thread.start()

    def _robot_links(self, args) -> None:
        """A robot link per recorded robot and the Robot panel (raises ReplayError on a joint mismatch)."""
        from .robots import ReplayRobot, ReplayRobotPanel

        def on_event(robot, kind, detail):
            if self.panel is not None:
                self.panel.on_event(robot, kind, detail)

        for name, cmd, _ghost in self.drawings:
            self.robots.append(ReplayRobot(self.server, name, cmd, self.rec.series(name, "commanded"), args,
                                           on_event=on_event))
        self.panel = ReplayRobotPanel(self.server, self.robots, on_stop=self.pause_playback)

    def start_robots(self) -> None:
        """Start the drivers and command threads (ZenohLinkError when a session cannot open)."""
        for r in self.robots:
            r.start()

    def pause_playback(self) -> None:
        self.playing = False

    def seek(self, time_s: float) -> None:
        """Jump the timeline to `time_s` s from the start (what the Time slider does)."""
        self.now = float(np.clip(self.t0 + time_s, self.t0, self.t1))
        self.show()

    def show(self) -> None:
        show_at(self.rec, self.drawings, self.now, self.target_handles)
        for r in self.robots:
            r.follow(self.now)
        from .telemetry import telemetry_markdown
        text = telemetry_markdown(self.rec, [name for name, _, _ in self.drawings], self.now)
        if text != self.telemetry_md.content:
            self.telemetry_md.content = text
        ev = [m for t, m in self.rec.events if t <= self.now][-8:]
        self.events_md.content = "**Events**\n\n" + ("\n".join(
            f"- {e['header']['stamp']['sec'] + e['header']['stamp']['nsec'] * 1e-9 - self.t0:.2f} s "
            f"{e.get('kind')}" for e in ev) or "none yet")

    def _loop(self) -> None:
        period = 1.0 / PLAYBACK_RATE_HZ
        last = time.monotonic()
        while not self._stop.wait(period):
            now = time.monotonic()
            dt, last = now - last, now
            if self.panel is not None:
                try:
                    self.panel.refresh()
                except Exception:
                    log.exception("replay robot panel")
            if not self.playing:
                continue
            try:
                self.now = min(self.t1, self.now + dt * self.speed)
                if self.now >= self.t1:
                    self.playing = False
                self._setting = True
                try:
                    self.time_slider.value = round(self.now - self.t0, 3)
                finally:
                    self._setting = False
                self.show()
            except Exception:
                log.exception("replay step")

    def close(self) -> None:
        """End playback; robot links Stop (decelerate to standstill within the limits), then close."""
        self.playing = False
        for r in self.robots:
            try:
                r.stop_and_close()
            except Exception:
                log.exception("closing the robot link of %s", r.name)
        self._stop.set()
        self.thread.join(2.0)
