"""Simulated robot: joints tracking their command within speed limits, behind a one-way latency both ways
(optionally with jitter and loss), reporting effort, temperature (sim_model.py) and the ack of commands."""

from __future__ import annotations

import collections
import random
import threading
import time
from typing import Callable

import numpy as np

from ..limits import JointLimits
from ..messages import JointState
from ..shaper import Shaper
from ..sim_model import THERMAL_TIME, JointTelemetry
from .base import Driver

__all__ = ["SimulatedRobot", "DelayLine", "SimDriver"]


class DelayLine:
    """Items become available `latency` seconds after they were put (FIFO, thread-safe).

    `jitter` J: each item's delay is latency + a uniform draw in [-J/2, J/2] (at least 0), never
    overtaking an earlier item (in order, like a TCP link: a late item holds back the ones
    behind it). `loss` P: each item is dropped with probability P. `seed` fixes the draws."""

    def __init__(self, latency: float, jitter: float = 0.0, loss: float = 0.0, seed: int | None = None):
        if not latency >= 0:
            raise ValueError(f"latency must be >= 0 s, not {latency}")
        if not jitter >= 0:
            raise ValueError(f"jitter must be >= 0 s, not {jitter}")
        if not 0 <= loss < 1:
            raise ValueError(f"loss must be a fraction in [0, 1), not {loss}")
        self.latency = float(latency)
        self.jitter = float(jitter)
        self.loss = float(loss)
        self.dropped = 0
        self._rng = random.Random(seed)
        self._q: collections.deque = collections.deque()
        self._lock = threading.Lock()

    def put(self, now: float, item) -> None:
        with self._lock:
            if self.loss and self._rng.random() < self.loss:
                self.dropped += 1
                return
            due = now + max(0.0, self.latency + (self._rng.random() - 0.5) * self.jitter)
            if self._q and due < self._q[-1][0]:
                due = self._q[-1][0]
            self._q.append((due, item))

    def take(self, now: float) -> list:
        """Every item due at `now`, oldest first."""
        out = []
        with self._lock:
            while self._q and self._q[0][0] <= now:
                out.append(self._q.popleft()[1])
        return out


class SimulatedRobot:
    """The robot's own controller: each joint follows the latest command position within its limits."""

    def __init__(self, limits: JointLimits, initial=None, gravity: Callable | None = None,
                 thermal_time: float = THERMAL_TIME):
        self.limits = limits
        q0 = np.clip(np.zeros(limits.n) if initial is None else np.asarray(initial, dtype=float),
                     limits.lower, limits.upper)
        self._shaper = Shaper(limits.vmax, limits.amax, limits.lower, limits.upper, q0)
        self.target: np.ndarray | None = None
        self.seq = 0
        self.ack: int | None = None  # seq of the last command taken
        self.telemetry = JointTelemetry(limits.revolute, gravity, thermal_time)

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
        self.ack = state.seq

    def step(self, now: float, dt: float) -> JointState:
        """Move for dt seconds and return the measured state stamped `now`."""
        if dt > 0:
            self._shaper.step(self.target, dt)  # target None: brake / hold
        self.seq += 1
        q, v = self._shaper.position.copy(), self._shaper.velocity.copy()
        self.telemetry.step(q, v, dt)
        return JointState(now, list(self.limits.names), q, v, self.seq,
                          effort=self.telemetry.effort.copy(), temperature=self.telemetry.temperature.copy(),
                          ack=self.ack)


class SimDriver(Driver):
    """In-process simulated robot (`--driver sim`): commands and states each delayed by `latency` s
    (plus `jitter`, dropped with probability `loss`: see DelayLine).

    With `thread=False` nothing runs by itself: call `advance(now)` (tests use a fake clock)."""

    name = "sim"

    def __init__(self, limits: JointLimits, latency: float = 0.1, rate: float = 100.0, initial=None,
                 clock=time.time, thread: bool = True, jitter: float = 0.0, loss: float = 0.0,
                 seed: int | None = None, gravity: Callable | None = None, thermal_time: float = THERMAL_TIME):
        super().__init__()
        if not rate > 0:
            raise ValueError(f"rate must be > 0 Hz, not {rate}")
        self.robot_limits = limits
        self._gravity, self._thermal_time = gravity, thermal_time
        self.robot: SimulatedRobot | None = SimulatedRobot(limits, initial, gravity, thermal_time)
        self.latency = float(latency)
        self.jitter, self.loss = float(jitter), float(loss)
        self.rate = float(rate)
        self._to_robot = DelayLine(latency, jitter, loss, seed)
        self._from_robot = DelayLine(latency, jitter, loss, None if seed is None else seed + 1)
        self._seq = 0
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
        self._seq += 1
        now = self._clock()
        self._sent(self._seq, now, position)
        self._to_robot.put(now, JointState(stamp, list(names), np.array(position, dtype=float),
                                           np.array(velocity, dtype=float), self._seq))

    def kill(self) -> None:
        """The simulated robot dies: no more states (those already in transit still arrive)."""
        self.robot = None

    def restart(self, initial) -> None:
        """A new simulated robot at `initial` (SI q), as after a controller restart."""
        self.robot = SimulatedRobot(self.robot_limits, initial, self._gravity, self._thermal_time)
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
        return {"latency": self.latency, "jitter": self.jitter, "loss": self.loss,
                "dropped": self._to_robot.dropped + self._from_robot.dropped}
