"""One live robot on the server: its kinematics, engine, serial sensors, scene view, constraints and status.

`LiveRobot.build()` draws the robot (`RobotView` at `/robots/<robot>`, lifted so that it
stands on the grid), opens the serial sensors its constraints use and gives each declared
sensor constraint its gizmo (`ConstraintSet`). The publisher calls `publish()`; the GUI
thread calls `update_warnings()` and `singularity()`.
"""

from __future__ import annotations

import logging
import threading
from typing import TYPE_CHECKING, Any

import numpy as np
import viser

from ..engine import Engine
from ..geometry import meshes
from .constraints import Constraint, ConstraintSet
from .drawing.robot_view import RobotView, safe_name
from .status import Singularity, constraint_level, task_singular_values, warning_color, STATUS_COLORS

if TYPE_CHECKING:
    from ..model import Document, Robot
    from .drawing.ghost import Ghost

log = logging.getLogger(__name__)


class LiveRobot:
    """One robot driven on the server (kinematics, engine, sensors, nodes, gizmos)."""

    def __init__(self, server: viser.ViserServer, doc: Document, robot: Robot, offset: np.ndarray,
                 label_prefix: str, extent: float, rate: float, changed: threading.Event, notes: list[str],
                 urgent: threading.Event | None = None, engine: str = "thread"):
        from ..kinematics import Kinematics

        self.server = server
        self.doc = doc
        self.robot = robot
        self.name = safe_name(robot.name)
        self.root = f"/robots/{self.name}"
        self.prefix = label_prefix  # "<robot> " before GUI labels when several robots are shown
        self.changed = changed  # set when something must be published
        self.notes = notes
        self.kin = Kinematics(robot)
        if engine == "process":  # the fixed-rate thread away from viser's interpreter lock
            from ..engine.remote import ProcessEngine
            self.engine: Engine = ProcessEngine(self.kin, robot, rate=rate)
        else:
            self.engine = Engine(self.kin, rate=rate)
        self.engine.subscribe(changed, urgent)  # urgent: the answer to an operator's input
        self.offset = np.asarray(offset, dtype=float)
        self.extent = extent
        self.has_loops = bool(robot.loops)
        self.joints = list(self.kin.joints)
        self.sensors: dict[int, Any] = {}  # serial sensors by id
        self.view = RobotView(server, robot, self.root, meshes.geometry_radius(extent), position=self.offset,
                              on_click=self.on_link_click, notes=notes)
        self.lift = 0.0  # z added to the placement so the robot stands on the grid at home
        self.constraints = ConstraintSet(self)
        self.sing = Singularity()
        self.recorder: Any = None  # the app's SessionRecorder (raw readings, events, measured joints)
        # GUI handles of this robot (the panels fill them)
        self.sliders: dict[int, viser.GuiSliderHandle] = {}
        self.slider_touched: dict[int, float] = {}
        self.table_md: viser.GuiMarkdownHandle | None = None
        # with a robot link (App._link_robot): the Teleop binding and the measured-robot Ghost
        self.teleop: Any = None  # a Teleop (teleop.py, which imports this module)
        self.ghost: Ghost | None = None

    # -- building -------------------------------------------------------------------------
    def build(self) -> None:
        self.view.build(self.engine.poses())
        self.server.scene.add_frame(f"{self.root}/gizmos", show_axes=False)
        # stand on the grid: a robot whose geometry reaches below z = 0 at home (a Delta hangs
        # below its base) is lifted by the placement frame; link poses stay in the base frame
        self.lift = max(0.0, -float(self.view.bounds[0][2]))
        if self.lift > 0.0:
            self.offset = self.offset + np.array([0.0, 0.0, self.lift])
            self.view.move_root(self.offset)
        self._open_sensors()
        self.constraints.build_declared()

    def _open_sensors(self) -> None:
        for sid, spec in self.doc.sensors.items():
            if spec.device in ("spaceball", "magellan") and spec.port:
                used = any(sid in c.sensors for c in self.robot.sensor_constraints)
                if not used:
                    continue
                try:
                    from ..sensors.serial_port import SerialDeviceSensor
                    s = SerialDeviceSensor(sid, spec.port, device=spec.device, baud=spec.baud,
                                           translation=spec.translation, rotation=spec.rotation)
                    self._observe(s)
                    s.start()
                    self.sensors[sid] = s
                except Exception as exc:  # a missing driver or port must not stop the app
                    log.warning("sensor %s (%s on %s) unavailable: %s", sid, spec.device, spec.port, exc)
                    self.notes.append(f"sensor {sid} ({spec.device} on {spec.port}) unavailable: {exc}")

    def _observe(self, sensor) -> None:
        """Copy every reading the device pushes (and its buttons held) to the recorder."""
        push, held = sensor.push, [()]

        def on_event(ev) -> None:
            if hasattr(ev, "pressed"):  # a Buttons event: the numbered keys held (the channel's integers)
                held[0] = tuple(sorted(int(k) for k in ev.pressed if str(k).isdigit()))

        def observed(reading) -> None:
            push(reading)
            rec = self.recorder
            if rec is not None and rec.recording:
                node = next((n for n, (s, _, _) in self.engine.attachments().items() if s is sensor), None)
                rec.on_reading(self.robot.name, sensor.name, reading, node, list(held[0]))

        sensor.on_event = on_event
        sensor.push = observed

    def node_name(self, nid: int) -> str:
        return self.view.node_name(nid)

    # -- constraints (see ConstraintSet) ----------------------------------------------------
    def add_constraint(self, node: int, sensors: tuple[int, ...] = (), runtime: bool = True) -> Constraint:
        return self.constraints.add(node, sensors, runtime)

    def remove_constraint(self, node: int) -> None:
        self.constraints.remove(node)

    def set_choice(self, node: int, choice: str) -> None:
        self.constraints.set_choice(node, choice)

    def on_link_click(self, nid: int, client_id: int | None = None) -> None:
        self.constraints.on_link_click(nid, client_id)

    # -- per frame --------------------------------------------------------------------------
    def publish(self) -> int:
        """Queue pose updates of nodes and released gizmos that moved (inside atomic());
        returns how many nodes were set (0: nothing to send)."""
        poses = self.engine.poses()
        n = self.view.publish(poses)
        return n + self.constraints.publish(poses, self.view.poses.quat)

    def update_warnings(self, now: float) -> None:
        """Colour each gizmo's status marker (and the link: body, graphics files)."""
        status = getattr(self.engine.last_result, "status", None)
        poses = self.engine.poses()
        cs = self.constraints
        with cs.lock:
            cons = list(cs.by_node.values())
        for c in cons:
            level = constraint_level(c, self.engine.target(c.node), poses.get(c.node), status, now)
            with cs.lock:  # remove (another thread) restores the colours
                if level == c.level or cs.by_node.get(c.node) is not c:
                    continue
                c.level = level
                if c.marker is not None:
                    c.marker.color = STATUS_COLORS[level]
                self.view.tint(c.node, warning_color(level))

    def singularity(self) -> tuple[float | None, float | None, int | None]:
        """(smallest singular value, manipulability, node) of the dragged link's task.

        The task: with loops, the solver's target Jacobian projected on the loop constraints'
        null space (`result.singular_values`); without, the rows of kin.jacobian(q, node) the
        node's sensor drives."""
        node = self.constraints.dragged
        if node is None:
            cons = sorted(self.constraints.by_node)
            node = cons[0] if cons else None
        sv = None
        if self.has_loops:
            raw = getattr(self.engine.last_result, "singular_values", None)
            if raw is not None and len(np.atleast_1d(raw)):
                sv = np.sort(np.atleast_1d(np.asarray(raw, dtype=float)))[::-1]
        if sv is None and node is not None:
            c = self.constraints.by_node.get(node)
            rows = slice(0, 3) if (c is not None and c.rotation == 0) else slice(0, 6)
            J = np.asarray(self.kin.jacobian(self.engine.q, node), dtype=float)[rows]
            sv = task_singular_values(J)
        return self.sing.measure(sv, node)

    # -- lifecycle --------------------------------------------------------------------------
    def start(self) -> None:
        self.engine.start()

    def close(self) -> None:
        if self.teleop is not None:
            self.teleop.unbind()  # the link holds its last target
        if self.ghost is not None:
            self.ghost.close()
        self.engine.stop()
        for s in self.sensors.values():
            try:
                s.close()
            except Exception:
                log.exception("closing sensor %s", getattr(s, "name", "?"))
        self.sensors.clear()

    def remove_nodes(self) -> None:
        self.view.remove()
