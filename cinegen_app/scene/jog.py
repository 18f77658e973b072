"""Jogging: hold-to-move and exact steps of the dragged link (or the first gizmo), Cartesian or per joint.

No viser here (the buttons are in drive_panel.py). A jog moves the same target a gizmo drag
moves: the constraint's `GizmoSensor` gets a new absolute pose (Cartesian jog), or the joint is
set / locked the way its slider does it (joint jog). The engine then solves it like a drag, so
loop closures, pins, collision rows and joint limits hold, and with a robot link the command
goes through the link's shaper and safety like every other engine q.

- Frames: `world` (the world axes; a robot's placement is a translation, so they are the
  robot base axes too), `base` (the robot base frame), `tool` (the jogged link's own frame,
  turned about its own origin). Translation +X..-Z, rotation +Rx..-Rz.
- Speed: `speed` (0..1, the GUI's "Jog speed (%)") of `LINEAR_SPEED_MAX` / `ANGULAR_SPEED_MAX`
  (Cartesian) and of each joint's velocity limit (`robot.limits.joint_limits`).
- Steps: `step(...)` moves the target once by exactly `STEPS[label]` (mm / deg) from where
  the link is now.
- Hold: `hold(...)` is called for every hold message of a pressed button (viser sends them at
  `HOLD_HZ` while it is pressed; there is no release message). `update(now)` (the jog thread,
  every display period) advances the target by speed x elapsed time and ends the burst when
  no hold message came for `HOLD_TIMEOUT_S`: the target is then put where the link is, so the
  robot stops. Releasing the button, or a lost hold message, is a deadman.
- The target never runs more than `MAX_LEAD_M` / `MAX_LEAD_RAD` ahead of the link (against a
  limit or a collision the jog waits instead of winding up a target far away).

Every function takes `now` (monotonic seconds) so that tests drive the clock.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Callable, Iterable

import numpy as np

from ..engine.targets import apply_delta
from ..rotations import matrix_to_rotvec

if TYPE_CHECKING:
    from .live import LiveRobot

log = logging.getLogger(__name__)

#: The "Jog frame" choices.
FRAMES = ("world", "base", "tool")
#: The "Jog step" choices: label -> (mm, deg) per click; None: continuous (hold to move).
STEPS = {"continuous": None, "1 mm / 1°": (1.0, 1.0), "10 mm / 10°": (10.0, 10.0)}
#: Cartesian speed at 100 % (the reduced speed of manual mode on industrial robots, 250 mm/s).
LINEAR_SPEED_MAX = 0.25
#: Angular speed at 100 %, rad/s.
ANGULAR_SPEED_MAX = math.radians(45.0)
#: Rate of the hold messages a pressed jog button sends, Hz.
HOLD_HZ = 30.0
#: A burst ends when no hold message came for this long, s (two hold periods and a display
#: period: a release stops the robot within 0.1 s).
HOLD_TIMEOUT_S = 2.0 / HOLD_HZ + 1.0 / 60.0
#: The most a Cartesian jog target leads its link, m / rad.
MAX_LEAD_M = 0.005
MAX_LEAD_RAD = math.radians(3.0)
#: A held button whose hold messages resume this soon after its burst ended (a late message, a
#: busy browser) continues that burst: the same undo step, s.
RESUME_S = 0.3
#: The jog thread's rate (the display rate), Hz.
UPDATE_HZ = 60.0
#: Axis names in button order: translation then rotation.
AXES = ("X", "Y", "Z", "Rx", "Ry", "Rz")


def button_label(axis: str, sign: int) -> str:
    """'+X', '−Rz', ... (the GUI's labels; a true minus sign)."""
    return ("+" if sign > 0 else "−") + axis


def joint_label(index: int, sign: int, prefix: str = "") -> str:
    """'J1 +', 'J1 −' (1-based joint number)."""
    return f"{prefix}J{index + 1} " + ("+" if sign > 0 else "−")


def jog_delta(axis: str, amount: float) -> np.ndarray:
    """The 6-vector increment (m, rad) of `amount` (m or rad) along / about `axis`."""
    d = np.zeros(6)
    d[AXES.index(axis)] = amount
    return d


def moved(T: np.ndarray, axis: str, amount: float, frame: str) -> np.ndarray:
    """Pose `T` (base frame) moved by `amount` (m or rad) along / about `axis` of `frame`."""
    if frame not in FRAMES:
        raise ValueError(f"jog frame must be one of {FRAMES}, not {frame!r}")
    return apply_delta(T, jog_delta(axis, amount), "link" if frame == "tool" else "world")


def lead(target: np.ndarray, actual: np.ndarray) -> tuple[float, float]:
    """How far the target is ahead of the link: (m, rad)."""
    dp = float(np.linalg.norm(target[:3, 3] - actual[:3, 3]))
    dr = float(np.linalg.norm(matrix_to_rotvec(actual[:3, :3].T @ target[:3, :3])))
    return dp, dr


@dataclass
class Burst:
    """One held jog button: what it moves and since when."""

    robot: "LiveRobot"
    axis: str  # one of AXES, or "J<i>" for a joint (index in `joint`)
    sign: int
    frame: str
    node: int | None  # Cartesian: the jogged node
    joint: int | None  # joint jog: the index in q
    last_hold: float
    last_update: float
    target: np.ndarray | None = None  # Cartesian: the jog target (base frame)
    distance: float = 0.0  # m or rad moved so far
    extra: dict = field(default_factory=dict)


class Jogger:
    """The jog state of an app: `robots()` gives the live robots shown."""

    def __init__(self, robots: Callable[[], Iterable["LiveRobot"]], changed: threading.Event | None = None):
        self.robots = robots
        self.changed = changed
        self.frame = "world"
        self.speed = 0.25  # share of the limits (the GUI shows %)
        self.step_label = "continuous"
        self.burst: Burst | None = None
        self.lock = threading.RLock()
        self._limits: dict[int, object] = {}  # id(robot) -> its JointLimits
        self._ended: tuple[object, float] = (None, -1e9)  # (what the last burst moved, when it ended)
        #: called with the robot before a jog burst or step moves it (the undo history)
        self.on_start: Callable[["LiveRobot"], None] = lambda r: None
        #: called after a burst ended (the robot stopped)
        self.on_end: Callable[["LiveRobot"], None] = lambda r: None

    # -- what is jogged ---------------------------------------------------------------------
    def pick(self) -> tuple["LiveRobot", int] | None:
        """(robot, node) jogged: the dragged link of the first robot that has one, else the
        first gizmo (lowest node) of the first robot with gizmos; None when there is none."""
        robots = list(self.robots())
        for r in robots:
            node = r.constraints.dragged
            if node is not None and node in r.constraints:
                return r, node
        for r in robots:
            nodes = sorted(r.constraints)
            if nodes:
                return r, nodes[0]
        return None

    def step_size(self) -> tuple[float, float] | None:
        """(m, rad) of one click, None in continuous mode."""
        s = STEPS.get(self.step_label)
        return None if s is None else (s[0] / 1000.0, math.radians(s[1]))

    # -- Cartesian --------------------------------------------------------------------------
    def _grab(self, r: "LiveRobot", node: int):
        """The constraint of `node`, switched to its gizmo (as grabbing the gizmo does)."""
        from .constraints import GIZMO
        cs = r.constraints
        with cs.lock:
            c = cs.get(node)
            if c is None:
                return None
            if c.choice != GIZMO or node not in r.engine.attachments():
                cs.set_choice(node, GIZMO)
                cs.on_choice(c)
            cs.dragged = node
        return c

    def _begin(self, r: "LiveRobot", what: tuple, now: float) -> None:
        """A burst begins: one undo step, unless it resumes the burst that just ended."""
        last, at = self._ended
        if last != (id(r),) + what or now - at > RESUME_S:
            self.on_start(r)

    def _push(self, r: "LiveRobot", c, T: np.ndarray) -> None:
        if c.gizmo_sensor.push_matrix(T):
            c.last_pose = T.copy()
            r.engine.wake()
        if self.changed is not None:
            self.changed.set()

    def step(self, axis: str, sign: int, now: float | None = None) -> bool:
        """One exact step (the current "Jog step") along / about `axis`: the jogged link's
        target moved from where the link is. False when nothing can be jogged."""
        size = self.step_size() or (STEPS["1 mm / 1°"][0] / 1000.0, math.radians(STEPS["1 mm / 1°"][1]))
        picked = self.pick()
        if picked is None:
            return False
        r, node = picked
        with self.lock:
            self.end(now)
            c = self._grab(r, node)
            if c is None:
                return False
            self.on_start(r)
            amount = sign * (size[1] if axis.startswith("R") else size[0])
            T = moved(r.engine.poses()[node], axis, amount, self.frame)
            self._push(r, c, T)
        return True

    def hold(self, axis: str, sign: int, now: float | None = None) -> bool:
        """A hold message of the `axis` / `sign` button: start or keep a continuous burst."""
        now = time.monotonic() if now is None else now
        with self.lock:
            b = self.burst
            if b is not None and b.joint is None and (b.axis, b.sign) == (axis, sign):
                b.last_hold = now
                return True
            self.end(now)
            picked = self.pick()
            if picked is None:
                return False
            r, node = picked
            c = self._grab(r, node)
            if c is None:
                return False
            self._begin(r, (node, axis, sign), now)
            c.gizmo_sensor.dragging = True  # the dragged level while held, like a gizmo drag
            T = np.array(r.engine.poses()[node], dtype=float)
            self.burst = Burst(r, axis, sign, self.frame, node, None, now, now, target=T)
            self.burst.extra["constraint"] = c
        return True

    # -- joints -----------------------------------------------------------------------------
    def _joint_limits(self, r: "LiveRobot"):
        known = self._limits.get(id(r))
        if known is None or known[0] is not r:
            from ..robot.limits import joint_limits
            known = self._limits[id(r)] = (r, joint_limits(r.robot, r.kin))
        return known[1]

    def _set_joint(self, r: "LiveRobot", i: int, value: float) -> None:
        """Like the joint's slider: a motor or a joint of a closed loop is locked (the rest
        follows), a joint of a serial robot is set."""
        jid = r.joints[i]
        link = r.robot.links[jid]
        lo, hi = self._joint_limits(r).lower[i], self._joint_limits(r).upper[i]
        if np.isfinite(lo) and np.isfinite(hi):
            value = min(max(value, lo), hi)
        r.slider_touched[jid] = time.monotonic()
        if link.actuated or r.has_loops:
            r.engine.set_passive(None, True)
            r.engine.set_lock(jid, value)
        else:
            r.engine.set_joint(jid, value)
        if self.changed is not None:
            self.changed.set()

    def _joint_now(self, r: "LiveRobot", i: int) -> float:
        jid = r.joints[i]
        locks = r.engine.locks
        return float(locks[jid]) if jid in locks else float(r.engine.q[i])

    def joint_step(self, r: "LiveRobot", i: int, sign: int, now: float | None = None) -> None:
        """One step of joint `i` (index in q): the Jog step's mm or degrees."""
        size = self.step_size() or (STEPS["1 mm / 1°"][0] / 1000.0, math.radians(STEPS["1 mm / 1°"][1]))
        with self.lock:
            self.end(now)
            self.on_start(r)
            revolute = bool(self._joint_limits(r).revolute[i])
            self._set_joint(r, i, self._joint_now(r, i) + sign * (size[1] if revolute else size[0]))

    def joint_hold(self, r: "LiveRobot", i: int, sign: int, now: float | None = None) -> None:
        """A hold message of joint `i`'s button."""
        now = time.monotonic() if now is None else now
        with self.lock:
            b = self.burst
            if b is not None and b.robot is r and b.joint == i and b.sign == sign:
                b.last_hold = now
                return
            self.end(now)
            self._begin(r, ("joint", i, sign), now)
            self.burst = Burst(r, f"J{i + 1}", sign, self.frame, None, i, now, now)
            self.burst.extra["value"] = self._joint_now(r, i)

    # -- the burst --------------------------------------------------------------------------
    def update(self, now: float | None = None) -> None:
        """Advance a held burst to `now`, or end it when its hold messages stopped."""
        now = time.monotonic() if now is None else now
        with self.lock:
            b = self.burst
            if b is None:
                return
            if now - b.last_hold > HOLD_TIMEOUT_S:
                self.end(now)
                return
            dt = max(0.0, now - b.last_update)
            b.last_update = now
            if dt <= 0.0:
                return
            if b.joint is not None:
                lim = self._joint_limits(b.robot)
                vmax = float(lim.vmax[b.joint])
                value = b.extra["value"] + b.sign * self.speed * vmax * dt
                b.extra["value"] = min(max(value, lim.lower[b.joint]), lim.upper[b.joint])
                b.distance += self.speed * vmax * dt
                self._set_joint(b.robot, b.joint, b.extra["value"])
                return
            rotation = b.axis.startswith("R")
            actual = b.robot.engine.poses()[b.node]
            dp, dr = lead(b.target, actual)
            if (dr if rotation else dp) >= (MAX_LEAD_RAD if rotation else MAX_LEAD_M):
                return  # the link does not follow (a limit, a collision): wait for it
            v = self.speed * (ANGULAR_SPEED_MAX if rotation else LINEAR_SPEED_MAX)
            b.target = moved(b.target, b.axis, b.sign * v * dt, b.frame)
            b.distance += v * dt
            self._push(b.robot, b.extra["constraint"], b.target)

    def end(self, now: float | None = None) -> None:
        """End the held burst (if any): the target is put where the link is, the robot stops."""
        now = time.monotonic() if now is None else now
        with self.lock:
            b, self.burst = self.burst, None
            if b is not None:
                what = (b.node, b.axis, b.sign) if b.joint is None else ("joint", b.joint, b.sign)
                self._ended = ((id(b.robot),) + what, now)
        if b is None:
            return
        if b.joint is None:
            c = b.extra["constraint"]
            c.gizmo_sensor.dragging = bool(c.dragging)
            c.gizmo_sensor.rezero()  # the engine snaps the target onto the link: no run-on
            b.robot.engine.wake()
            b.robot.constraints.gizmo_poses.forget(b.robot.constraints.gizmo_name(b.node))
        if self.changed is not None:
            self.changed.set()
        try:
            self.on_end(b.robot)
        except Exception:
            log.exception("jog end")

    def run(self, stop: threading.Event) -> None:
        """The jog thread: `update` every display period until `stop`."""
        while not stop.wait(1.0 / UPDATE_HZ):
            try:
                self.update()
            except Exception:
                log.exception("jog")
