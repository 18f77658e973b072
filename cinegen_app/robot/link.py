"""The robot link: shaper + driver + command thread, with the enable / stop / watchdog state machine."""

from __future__ import annotations

import collections
import logging
import threading
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from .drivers.base import Driver
from .limits import JointLimits
from .shaper import Shaper

#: A new target is commanded at once when this share of a command period has passed since the
#: last command (else at that moment): the stream's rate never exceeds its rate / EARLY_FRACTION.
EARLY_FRACTION = 0.5

__all__ = ["RobotLink", "RobotStatus", "RobotEvent", "LINK_WAITING", "LINK_OK", "LINK_LOST"]

log = logging.getLogger("cinegen.robot")

LINK_WAITING, LINK_OK, LINK_LOST = "waiting", "ok", "lost"

#: a measured joint slower than this fraction of its vmax counts as standing still
SETTLED = 0.01


@dataclass
class RobotEvent:
    time: float  # Unix s
    kind: str  # connected, enabled, disabled, stopped, link lost, link back, tracking error,
    #            tracking ok, limit, bad message, commander, refused
    detail: str


@dataclass
class RobotStatus:
    """A snapshot for the Robot panel (SI values; the GUI converts to mm / deg)."""

    driver: str
    link: str  # waiting | ok | lost
    enabled: bool
    stopped: bool  # Stop latched (cleared by enable)
    command_rate: float  # Hz, measured over the last second
    measured_age: float | None  # s since the latest measured state arrived
    tracking_error: float  # worst |commanded - measured| over the joints now (rad or m)
    worst_tracking_error: float  # the worst since start / reset_worst()
    worst_joint: str  # the joint of tracking_error
    bad_messages: int
    last_bad: str
    commands_sent: int
    limit_joints: list[str] = field(default_factory=list)  # targets clipped to position limits
    measured: np.ndarray | None = None
    commanded: np.ndarray | None = None
    driver_info: dict = field(default_factory=dict)
    #: round trip measured from the robot's ack: {"median", "p95", "last", "samples", "at"} s, or
    #: None while the robot has acknowledged nothing
    latency: dict | None = None


class RobotLink:
    """Streams shaped commands at `command_rate` while enabled; holds the measured robot otherwise.

    - disabled (the start): the command decelerates to standstill and holds; once it is at rest
      and the measured robot has stood still (|v| < SETTLED * vmax) for `settle` s, it is reset to
      the measured q: the stream commands where the robot is, zero velocity. `set_target` is kept
      for later. (A robot waiting for late commands stands still too, for a moment: the wait
      keeps such a pause from being taken for a robot that has settled.)
    - enabled: the command follows the latest `set_target(q)` through the shaper.
    - `stop()`: disable + latch; the command decelerates within the acceleration limits.
    - watchdog: no measured state for `timeout` s -> link lost, nothing is sent, motion disabled
      (when `disable_on_lost`); when states return the shaper restarts from the measured state.
    """

    def __init__(self, driver: Driver, limits: JointLimits, command_rate: float = 100.0,
                 timeout: float = 0.5, tracking_threshold=None, disable_on_lost: bool = True,
                 on_event: Callable[[str, str], None] | None = None,
                 on_connect: Callable[[np.ndarray], None] | None = None,
                 on_measured: Callable[[object], None] | None = None,
                 clock: Callable[[], float] = time.time, max_events: int = 1000,
                 settle: float | None = None):
        if not command_rate > 0:
            raise ValueError(f"command_rate must be > 0 Hz, not {command_rate}")
        if not timeout > 0:
            raise ValueError(f"timeout must be > 0 s, not {timeout}")
        self.driver = driver
        self.limits = limits
        self.names = list(limits.names)
        self.command_rate = float(command_rate)
        self.period = 1.0 / self.command_rate
        self.timeout = float(timeout)
        #: s the measured robot stands still before the held command is reset onto it (default: timeout)
        self.settle = self.timeout if settle is None else float(settle)
        if not self.settle >= 0:
            raise ValueError(f"settle must be >= 0 s, not {settle}")
        self._still_since: float | None = None
        if tracking_threshold is None:  # 2 deg per revolute joint, 5 mm per prismatic one
            tracking_threshold = np.where(limits.revolute, np.radians(2.0), 0.005)
        self.tracking_threshold = np.broadcast_to(np.asarray(tracking_threshold, dtype=float), (limits.n,)).copy()
        self.disable_on_lost = disable_on_lost
        self.on_event = on_event
        self.on_connect = on_connect
        #: called (command thread, outside the lock) with each new measured JointState: the recorder
        self.on_measured = on_measured
        self._last_measured = None
        self._clock = clock
        #: optional `source(now, dt, position, velocity) -> q target | None`, asked at each tick
        #: while enabled (in the command thread, under the link's lock: quick, no link calls): a
        #: trajectory player (tasks/run.py) picks each tick's target from the shaper's state; the
        #: shaper, Stop, the watchdog and the limits apply to it as to any target
        self.target_source: Callable | None = None
        self.shaper = Shaper(limits.vmax, limits.amax, limits.lower, limits.upper)
        self.events: collections.deque[RobotEvent] = collections.deque(maxlen=max_events)
        self._lock = threading.RLock()
        self._pending: list[tuple[str, str]] = []
        self._connect_q: np.ndarray | None = None
        self._target: np.ndarray | None = None
        self._enabled = False
        self._stopped = False
        self._link = LINK_WAITING
        self._last_tick: float | None = None
        self._sent_times: collections.deque[float] = collections.deque(maxlen=max(2, int(self.command_rate) + 1))
        self._commands_sent = 0
        self._commanded: np.ndarray | None = None
        self._measured_q: np.ndarray | None = None
        self._measured_age: float | None = None
        self._err = 0.0
        self._worst = 0.0
        self._worst_joint = ""
        self._tracking_bad = False
        self._clipped = np.zeros(limits.n, dtype=bool)
        self._bad_seen = 0
        self._bad_reported_at = -1e9
        self._thread: threading.Thread | None = None
        self._stop_thread = threading.Event()
        self._wake = threading.Event()  # a new target arrived (set_target)
        driver.set_event_sink(self._emit)

    # ------------------------------------------------------------------ events
    def _emit(self, kind: str, detail: str) -> None:
        """Record an event from outside the state lock (driver threads); callbacks run unlocked."""
        with self._lock:
            self._pending.append((kind, detail))
        self._flush()

    def _flush(self) -> None:
        with self._lock:
            pending, self._pending = self._pending, []
            connect_q, self._connect_q = self._connect_q, None
        if connect_q is not None and self.on_connect is not None:
            try:
                self.on_connect(connect_q)
            except Exception:
                log.exception("robot on_connect callback failed")
        for kind, detail in pending:
            ev = RobotEvent(self._clock(), kind, detail)
            self.events.append(ev)
            log.info("robot %s: %s%s", self.driver.name, kind, f" ({detail})" if detail else "")
            if self.on_event is not None:
                try:
                    self.on_event(kind, detail)
                except Exception:  # a GUI callback must not kill the command thread
                    log.exception("robot on_event callback failed")

    # ------------------------------------------------------------------ controls (any thread)
    def set_target(self, q) -> None:
        """The commanded robot's joint values (SI, q order); streamed only while enabled."""
        q = np.array(q, dtype=float)
        if q.shape != (self.limits.n,) or not np.isfinite(q).all():
            raise ValueError(f"target must be {self.limits.n} finite joint values, not {q!r}")
        with self._lock:
            self._target = q
        self._wake.set()  # answered at once (`_run`), not on the next fixed tick

    def enable(self, on: bool = True) -> bool:
        """`Enable motion` on/off. Enabling clears a Stop latch; refused (False) unless the link is ok."""
        if not on:
            self.disable()
            return True
        with self._lock:
            if self._link != LINK_OK:
                self._pending.append(("refused", f"cannot enable motion: link {self._link}"))
                ok = False
            else:
                ok = True
                if not self._enabled:
                    self._enabled = True
                    self._stopped = False
                    self.shaper.release()
                    self._pending.append(("enabled", ""))
        self._flush()
        return ok

    def disable(self, reason: str = "") -> None:
        with self._lock:
            self._disable_locked(reason)
        self._flush()

    def _disable_locked(self, reason: str) -> None:
        if self._enabled:
            self._enabled = False
            self.shaper.stop()
            self._pending.append(("disabled", reason))

    def stop(self) -> None:
        """Stop: decelerate to standstill within the acceleration limits and latch (motion disabled)."""
        with self._lock:
            self._enabled = False
            self.shaper.stop()
            if not self._stopped:
                self._stopped = True
                self._pending.append(("stopped", "decelerating to standstill"))
        self._flush()

    def initial_q(self) -> np.ndarray | None:
        """Where the commanded robot must start: the measured q once connected, else None."""
        m = self.driver.measured()
        return None if m is None else m.position.copy()

    @property
    def enabled(self) -> bool:
        return self._enabled

    @property
    def stopped(self) -> bool:
        return self._stopped

    @property
    def link(self) -> str:
        return self._link

    def predicted(self) -> np.ndarray | None:
        """Where the measured robot will be once the commands already sent are applied (SI,
        limits order; prediction.py), or None before the first measured state."""
        lat = self.driver.round_trip.stats()
        return self.driver.history.predict(self.driver.measured(), self.limits,
                                           None if lat is None else lat["median"])

    def predicted_path(self) -> list[np.ndarray] | None:
        """The joints from the measured state to `predicted()`, one per command in flight."""
        lat = self.driver.round_trip.stats()
        return self.driver.history.predict_path(self.driver.measured(), self.limits,
                                                None if lat is None else lat["median"])

    def reset_worst(self) -> None:
        self._worst = 0.0

    # ------------------------------------------------------------------ the command cycle
    def tick(self, now: float | None = None) -> bool:
        """One command cycle at Unix time `now`; True when a command was sent."""
        now = self._clock() if now is None else now
        try:
            with self._lock:
                sent = self._tick_locked(now)
        finally:
            self._flush()
        sink = self.on_measured
        if sink is not None:
            m = self.driver.measured()
            if m is not None and m is not self._last_measured:
                self._last_measured = m
                try:
                    sink(m)
                except Exception:  # a listener (the recorder) must not stop the command stream
                    log.exception("robot on_measured callback failed")
        return sent

    def _tick_locked(self, now: float) -> bool:
        self._check_bad(now)
        m = self.driver.measured()
        if m is None:
            return False
        self._measured_age = age = now - m.received
        self._measured_q = m.position
        if age > self.timeout:
            if self._link != LINK_LOST and self._link != LINK_WAITING:
                self._link = LINK_LOST
                self._pending.append(("link lost", f"no measured state for {age:.2f} s"))
                if self.disable_on_lost:
                    self._disable_locked("link lost")
            self._last_tick = None
            return False
        if self._link != LINK_OK:
            first = self._link == LINK_WAITING
            self._link = LINK_OK
            self.shaper.resync(m.position)
            self._pending.append(("connected" if first else "link back",
                                  "command restarts from the measured state"))
            if first:
                if self._target is None:
                    self._target = m.position.copy()
                self._connect_q = m.position.copy()  # on_connect runs in _flush, unlocked
            self._last_tick = None
        # the real elapsed time (so the limits hold against the stamps), at most 3 periods
        dt = self.period if self._last_tick is None else min(now - self._last_tick, 3.0 * self.period)
        if dt < 1e-4:  # a repeated tick: nothing to send
            return False
        self._last_tick = now
        if self._enabled:
            target = self._target
            source = self.target_source
            if source is not None:
                fed = source(now, dt, self.shaper.position, self.shaper.velocity)
                if fed is not None:
                    fed = np.asarray(fed, dtype=float)
                    if fed.shape == (self.limits.n,) and np.isfinite(fed).all():
                        target = self._target = fed
            self._still_since = None
        else:
            target = None  # brake to standstill and hold
            if not (self.shaper.at_rest and np.all(np.abs(m.velocity) <= SETTLED * self.limits.vmax)):
                self._still_since = None
            else:
                if self._still_since is None:
                    self._still_since = now
                if now - self._still_since >= self.settle:
                    self.shaper.resync(m.position)  # the robot has settled: command exactly where it is
        pos, vel = self.shaper.step(target, dt)
        self.driver.send(now, self.names, pos, vel)
        self._commands_sent += 1
        self._sent_times.append(now)
        self._commanded = pos
        self._track(pos, m.position)
        if self._enabled:
            clipped = self.shaper.clipped.copy()
            if np.any(clipped & ~self._clipped):
                joints = [self.names[i] for i in np.flatnonzero(clipped & ~self._clipped)]
                self._pending.append(("limit", f"target beyond the position limits of {', '.join(joints)}"))
            self._clipped = clipped
        return True

    def _track(self, commanded, measured) -> None:
        err = np.abs(commanded - measured)
        i = int(np.argmax(err)) if err.size else 0
        self._err = float(err[i]) if err.size else 0.0
        self._worst_joint = self.names[i] if err.size else ""
        self._worst = max(self._worst, self._err)
        over = err > self.tracking_threshold
        if over.any() and not self._tracking_bad:
            self._tracking_bad = True
            j = int(np.argmax(err / self.tracking_threshold))
            self._pending.append(("tracking error", f"{self.names[j]} measured {err[j]:.4g} away from the command"))
        elif self._tracking_bad and np.all(err < 0.5 * self.tracking_threshold):
            self._tracking_bad = False
            self._pending.append(("tracking ok", ""))

    def _check_bad(self, now: float) -> None:
        n = self.driver.bad_messages
        if n != self._bad_seen and now - self._bad_reported_at >= 1.0:
            self._pending.append(("bad message", f"{n - self._bad_seen} ignored: {self.driver.last_bad}"))
            self._bad_seen = n
            self._bad_reported_at = now

    # ------------------------------------------------------------------ thread
    def start(self) -> None:
        """Start the driver and the `cinegen-robot-link` command thread."""
        self.driver.start()
        if self._thread is None:
            self._stop_thread.clear()
            self._thread = threading.Thread(target=self._run, name="cinegen-robot-link", daemon=True)
            self._thread.start()

    def _run(self) -> None:
        next_t = time.monotonic()
        while not self._stop_thread.is_set():
            self._wake.clear()  # a target from here on wakes the wait below
            try:
                self.tick()
            except Exception as exc:  # the link never dies: log, report, keep ticking
                log.exception("robot link tick failed")
                self._emit("error", str(exc))
            # fixed rate; a late tick is followed by at least half a period (no burst of catch-ups)
            last = time.monotonic()
            next_t = max(next_t + self.period, last + 0.5 * self.period)
            next_t = self._wait_next(last, next_t)

    def _wait_next(self, last: float, next_t: float) -> float:
        """Sleep until the next fixed tick, or until a new target once EARLY_FRACTION of a period
        has passed since the last command (the operator's input answered at once, the stream never
        faster than 1 / EARLY_FRACTION times its rate); returns the time the schedule goes on from."""
        early = last + EARLY_FRACTION * self.period
        while not self._stop_thread.is_set():
            now = time.monotonic()
            if now >= next_t:
                return next_t
            if self._wake.is_set():
                if now >= early:
                    return now  # this tick restarts the schedule
                self._stop_thread.wait(early - now)
            else:
                self._wake.wait(next_t - now)
        return next_t

    def stop_and_close(self, timeout: float = 5.0) -> None:
        """Ctrl-C of the server: Stop, keep streaming until standstill (or `timeout` s, or the link
        is not up), then close."""
        self.stop()
        t_end = time.monotonic() + timeout
        while self._thread is not None and self._link == LINK_OK and not self.shaper.at_rest:
            if time.monotonic() > t_end:
                log.warning("robot link: not at standstill after %.1f s, closing anyway", timeout)
                break
            time.sleep(self.period)
        self.close()

    def close(self) -> None:
        """Stop the thread and close the driver (`stop_and_close` brakes a moving robot first)."""
        self._stop_thread.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        self.driver.close()

    def status(self) -> RobotStatus:
        with self._lock:
            ts = list(self._sent_times)
            rate = (len(ts) - 1) / (ts[-1] - ts[0]) if len(ts) >= 2 and ts[-1] > ts[0] else 0.0
            return RobotStatus(
                driver=self.driver.name, link=self._link, enabled=self._enabled, stopped=self._stopped,
                command_rate=rate, measured_age=self._measured_age, tracking_error=self._err,
                worst_tracking_error=self._worst, worst_joint=self._worst_joint,
                bad_messages=self.driver.bad_messages, last_bad=self.driver.last_bad,
                commands_sent=self._commands_sent,
                limit_joints=[self.names[i] for i in np.flatnonzero(self._clipped)],
                measured=None if self._measured_q is None else self._measured_q.copy(),
                commanded=None if self._commanded is None else self._commanded.copy(),
                driver_info=self.driver.info(), latency=self.driver.round_trip.stats())
