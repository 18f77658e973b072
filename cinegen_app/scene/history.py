"""Undo / Redo of the robots' poses: each drag, jog burst, slider change or Reset is one step.

A step is the state of the robots it moved (joint vector and joint locks) taken when it began;
its end is the state when it is undone (kept for Redo). So the history holds the start and end
pose of every step, not every sample. `MAX_STEPS` steps are kept (the oldest dropped).

Undoing and redoing set the engine's q (`Engine.set_q`, targets re-snapped onto the links, so
no gizmo pulls the robot away again): with a robot link enabled the commanded robot then moves
back through the link's shaper within the joint limits, like after any other change of q.

Changes of the same slider within `MERGE_S` of each other are one step (a slider is dragged
through many values). No viser here: the buttons and hotkeys are in drive_panel.py.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from dataclasses import dataclass
from typing import TYPE_CHECKING, Callable, Iterable

import numpy as np

if TYPE_CHECKING:
    from .live import LiveRobot

#: Steps kept.
MAX_STEPS = 50
#: Changes of one slider closer than this are one step, s.
MERGE_S = 1.0


@dataclass
class RobotState:
    """What a step restores of one robot."""

    q: np.ndarray
    locks: dict[int, float]

    @classmethod
    def of(cls, r: "LiveRobot") -> "RobotState":
        return cls(np.array(r.engine.q, dtype=float), dict(r.engine.locks))

    def restore(self, r: "LiveRobot") -> None:
        e = r.engine
        e.release_lock(None)
        e.set_passive(None, False)
        e.set_q(self.q, rezero=True)
        for joint, value in self.locks.items():
            e.set_lock(joint, value)
        e.wake()


@dataclass
class Step:
    kind: str  # "drag", "jog", "slider", "reset", ...
    key: object  # what moved (merging: a slider's joint)
    states: dict[str, RobotState]  # robot name -> its state
    time: float


class History:
    """The undo and redo stacks of an app; `robots()` gives the live robots shown."""

    def __init__(self, robots: Callable[[], Iterable["LiveRobot"]], changed: threading.Event | None = None,
                 max_steps: int = MAX_STEPS):
        self.robots = robots
        self.changed = changed
        self.undo_stack: deque[Step] = deque(maxlen=max_steps)
        self.redo_stack: deque[Step] = deque(maxlen=max_steps)
        self.lock = threading.RLock()
        #: called after the stacks changed (the GUI greys the buttons)
        self.on_change: Callable[[], None] = lambda: None

    def _by_name(self) -> dict[str, "LiveRobot"]:
        return {r.name: r for r in list(self.robots())}

    def checkpoint(self, kind: str, robots: Iterable["LiveRobot"] | None = None, key: object = None,
                   now: float | None = None) -> bool:
        """A step begins: remember the state of `robots` (None: every robot shown). A change of
        the same `kind` and `key` (not None) within MERGE_S of the last one is the same step.
        Returns whether a new step was made."""
        now = time.monotonic() if now is None else now
        rs = list(self.robots()) if robots is None else list(robots)
        if not rs:
            return False
        with self.lock:
            last = self.undo_stack[-1] if self.undo_stack else None
            if (key is not None and last is not None and last.kind == kind and last.key == key
                    and now - last.time < MERGE_S):
                last.time = now
                return False
            self.undo_stack.append(Step(kind, key, {r.name: RobotState.of(r) for r in rs}, now))
            self.redo_stack.clear()
        self.on_change()
        return True

    def _swap(self, source: deque, target: deque) -> bool:
        robots = self._by_name()
        with self.lock:
            while source:
                step = source.pop()
                present = {n: s for n, s in step.states.items() if n in robots}
                if present:  # (a step of robots no longer shown is dropped)
                    break
            else:
                return False
            target.append(Step(step.kind, None, {n: RobotState.of(robots[n]) for n in present}, time.monotonic()))
            for n, s in present.items():
                s.restore(robots[n])
        if self.changed is not None:
            self.changed.set()
        self.on_change()
        return True

    def undo(self) -> bool:
        """Back to the state before the last step; False when there is none."""
        return self._swap(self.undo_stack, self.redo_stack)

    def redo(self) -> bool:
        """Repeat the last undone step; False when there is none."""
        return self._swap(self.redo_stack, self.undo_stack)

    def clear(self) -> None:
        """Forget every step (another robot file is shown)."""
        with self.lock:
            self.undo_stack.clear()
            self.redo_stack.clear()
        self.on_change()
