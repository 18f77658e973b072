"""Simulated robot: joints tracking their command within speed limits, behind a one-way latency both ways."""

from __future__ import annotations

import collections
import threading
import time

import numpy as np

from ..limits import JointLimits
from ..messages import JointState
from ..shaper import Shaper
from .base import Driver

__all__ = ["SimulatedRobot", "DelayLine", "SimDriver"]


class DelayLine:
    """Items become available `latency` seconds after they were put (FIFO, thread-safe)."""

    def __init__(self, latency: float):
        if not latency >= 0:
            raise ValueError(f"latency must be >= 0 s, not {latency}")
        self.latency = float(latency)
        self._q: collections.deque = collections.deque()
        self._lock = threading.Lock()

    def put(self, now: float, item) -> None:
        with self._lock:
            self._q.append((now + self.latency, item))

    def take(self, now: float) -> list:
        """Every item due at `now`, oldest first."""
        out = []
        with self._lock:
            while self._q and self._q[0][0] <= now:
                out.append(self._q.popleft()[1])
        return out


class SimulatedRobot:
    """The robot's own controller: each joint follows the latest command position within its limits."""

    def __init__(self, limits: JointLimits, initial=None):
        self.limits = limits
        q0 = np.clip(np.zeros(limits.n) if initial is None else np.asarray(initial, dtype=float),
                     limits.lower, limits.upper)
        self._shaper = Shaper(limits.vmax, limits.amax, limits.lower, limits.upper, q0)
        self.target: np.ndarray | None = None
        self.seq = 0

    @property
    def position(self) -> np.ndarray:
        return self._shaper.position.copy()

    def command(self, state: JointState) -> None:
        """Take a command; joints are matched by name, unknown names are ignored."""
        idx = {n: i for i, n in enumerate(state.name)}
        target = self.position if self.target is None else self.target.copy()
        for j, n in enumerate(self.limits.names):
            if n in idx:
                target[j] = state.position[idx[n]]
        self.target = target

    def step(self, now: float, dt: float) -> JointState:
        """Move for dt seconds and return the measured state stamped `now`."""
        if dt > 0:
            self._shaper.step(self.target, dt)  # target None: brake / hold
        self.seq += 1
        return JointState(now, list(self.limits.names), self._shaper.position.copy(),
                          self._shaper.velocity.copy(), self.seq)


class SimDriver(Driver):
    """In-process simulated robot (`--driver sim`): commands and states each delayed by `latency` s.

    With `thread=False` nothing runs by itself: call `advance(now)` (tests use a fake clock)."""

    name = "sim"

    def __init__(self, limits: JointLimits, latency: float = 0.1, rate: float = 100.0, initial=None,
                 clock=time.time, thread: bool = True):
        super().__init__()
        if not rate > 0:
            raise ValueError(f"rate must be > 0 Hz, not {rate}")
        self.robot_limits = limits
        self.robot: SimulatedRobot | None = SimulatedRobot(limits, initial)
        self.latency = float(latency)
        self.rate = float(rate)
        self._to_robot = DelayLine(latency)
        self._from_robot = DelayLine(latency)
        self._clock = clock
        self._use_thread = thread
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._last: float | None = None

    def start(self) -> None:
        self._last = None
        if self._use_thread and self._thread is None:
            self._stop.clear()
            self._thread = threading.Thread(target=self._run, name="cinegen-robot-sim", daemon=True)
            self._thread.start()

    def send(self, stamp, names, position, velocity) -> None:
        self._to_robot.put(self._clock(), JointState(stamp, list(names), np.array(position, dtype=float),
                                                     np.array(velocity, dtype=float)))

    def kill(self) -> None:
        """The simulated robot dies: no more states (those already in transit still arrive)."""
        self.robot = None

    def restart(self, initial) -> None:
        """A new simulated robot at `initial` (SI q), as after a controller restart."""
        self.robot = SimulatedRobot(self.robot_limits, initial)
        self._last = None

    def advance(self, now: float) -> None:
        """One robot tick at time `now`: deliver due commands, move, emit, deliver due states."""
        robot = self.robot
        cmds = self._to_robot.take(now)
        if robot is not None:
            for cmd in cmds:
                robot.command(cmd)
            dt = 0.0 if self._last is None else now - self._last
            self._last = now
            self._from_robot.put(now, robot.step(now, dt))
        for st in self._from_robot.take(now):
            st.received = now
            self._set_measured(st)

    def _run(self) -> None:
        period = 1.0 / self.rate
        next_t = time.monotonic()
        while not self._stop.is_set():
            self.advance(self._clock())
            next_t += period
            delay = next_t - time.monotonic()
            if delay < -period:
                next_t = time.monotonic()
                delay = 0.0
            self._stop.wait(max(delay, 0.0))

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None

    def info(self) -> dict:
        return {"latency": self.latency}
