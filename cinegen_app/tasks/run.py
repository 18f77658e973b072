"""Execution: a planned trajectory played through a `RobotLink` — its shaper, limits, Stop,
watchdog and Enable motion stay in charge — with pause / resume and progress.

Each command tick the player moves the task time on by the tick's dt (times a rate that ramps
between 0 and 1 for pause and resume) and hands the link the target that makes the shaper land
exactly on the trajectory: the shaper heads for a target at the speed that still stops there
(`braking_speed`), so the target placed at the braking distance of the wanted velocity gives that
velocity. When that velocity is not reachable within the acceleration limit in one tick (after a
Stop, a disable or a late start), the task time holds, the target is the trajectory's point and
the shaper converges on it within its limits; then the rate ramps up again from 0.
"""

from __future__ import annotations

import threading
import time
from typing import Callable

import numpy as np

from .plan import Plan

__all__ = ["TaskRunner", "braking_distance"]


def braking_distance(v, amax, dt):
    """Distance covered moving v*dt now and then braking by amax*dt per tick until standstill:
    the inverse of `robot.shaper.braking_speed` (its closed form, u = v/(a dt), m = floor(u):
    a dt^2 ((m+1) u - m (m+1) / 2))."""
    v = np.abs(np.asarray(v, dtype=float))
    ah = amax * dt
    u = v / ah
    m = np.floor(u)
    return ah * dt * ((m + 1.0) * u - m * (m + 1.0) / 2.0)


class TaskRunner:
    """Plays `plan` on `link` (SI, the link's joints = plan.robot.cols of the full q).

    states: ready -> running <-> paused -> done; stopped (Stop or link lost) ends it."""

    def __init__(self, plan: Plan, link, on_event: Callable[[str, str], None] | None = None,
                 ramp: float | None = None):
        self.plan = plan
        self.link = link
        self.traj = plan.trajectory
        self.cols = plan.robot.cols
        lim = plan.robot.limits
        self.vmax, self.amax = lim.vmax, lim.amax
        #: s for the rate to go from 1 to 0 (pause) or 0 to 1 (resume, slow start)
        self.ramp = float(ramp) if ramp is not None else float(2.0 * np.max(lim.vmax / lim.amax))
        self.on_event = on_event
        self.tau = 0.0
        self.rate = 0.0
        self.want = 1.0  # the rate asked for: 1 running, 0 paused
        self.state = "ready"
        self.segment = -1
        self._events = list(self.traj.events)
        self._next_event = 0
        self._held_ticks = 0
        self.exact_ticks = 0
        self._lock = threading.Lock()
        self._pending: list[tuple[str, str]] = []
        self.event_stamp = 0.0
        self._now = 0.0
        self._final = self.traj.sample([self.traj.duration])[0][0][self.cols]

    # ------------------------------------------------------------------ controls
    def start(self) -> None:
        """Begin at the task's start (the rate ramps up: a slow start)."""
        with self._lock:
            self.tau, self.rate, self.want, self.state = 0.0, 0.0, 1.0, "running"
            self._next_event = 0
            self.segment = -1
        self.link.target_source = self._source
        self._emit("task started", f"{len(self.traj.segments)} segments, {self.traj.duration:.2f} s")

    def pause(self) -> None:
        with self._lock:
            if self.state == "running":
                self.want = 0.0
                self.state = "paused"
        self._emit("task paused", f"at {self.tau:.2f} s")

    def resume(self) -> None:
        with self._lock:
            if self.state == "paused":
                self.want = 1.0
                self.state = "running"
        self._emit("task resumed", f"at {self.tau:.2f} s")

    def abort(self, reason: str = "stopped") -> None:
        with self._lock:
            if self.state in ("done", "stopped"):
                return
            self.state = "stopped"
        self.link.target_source = None
        self._emit("task stopped", reason)

    @property
    def time_left(self) -> float:
        return max(0.0, self.traj.duration - self.tau)

    def progress(self) -> str:
        seg = self.traj.segments[self.segment] if 0 <= self.segment < len(self.traj.segments) else None
        where = f"segment {self.segment + 1}/{len(self.traj.segments)} {seg.name!r}" if seg else "start"
        return f"{self.state}: {where}, {self.time_left:.1f} s left"

    def _emit(self, kind: str, detail: str) -> None:
        with self._lock:
            self._pending.append((kind, detail, time.time()))
        self.flush()

    def flush(self) -> None:
        """Deliver the pending events; `event_stamp` is each one's Unix time (for a segment or an
        action: the command tick that reached it) while its on_event runs."""
        with self._lock:
            pending, self._pending = self._pending, []
        if self.on_event is not None:
            for kind, detail, stamp in pending:
                self.event_stamp = stamp
                try:
                    self.on_event(kind, detail)
                except Exception:  # a listener must not stop the task
                    pass

    # ------------------------------------------------------------------ the link's tick
    def _q(self, tau: float) -> np.ndarray:
        return self.traj.sample([tau])[0][0][self.cols]

    def _source(self, now: float, dt: float, x: np.ndarray, v: np.ndarray):
        """The target of this tick (link thread, under the link's lock)."""
        with self._lock:
            if self.state in ("stopped", "ready"):
                return None
            if self.state == "done":
                return self._final
            self._now = now
            if self.link.stopped:
                self.state = "stopped"
                self._pending.append(("task stopped", "Stop", now))
                return None
            step = dt / self.ramp if self.ramp > 0 else 1.0
            rate = min(self.rate + step, self.want) if self.rate < self.want else max(self.rate - step, self.want)
            tau = min(self.tau + rate * dt, self.traj.duration)
            q_next = self._q(tau)
            vel = (q_next - x) / dt
            tol = 1e-9 * (1.0 + self.vmax)
            ok = np.all(np.abs(vel) <= self.vmax + tol) and np.all(np.abs(vel - v) <= self.amax * dt + tol)
            if ok:
                self.tau, self.rate = tau, rate
                self.exact_ticks += 1
                target = x + np.sign(vel) * braking_distance(vel, self.amax, dt)
            else:  # hold the task time; the shaper converges on the trajectory's point, then ramp up again
                self.rate = 0.0
                self._held_ticks += 1
                target = self._q(self.tau)
            self._progress_locked()
            return target

    def _progress_locked(self) -> None:
        seg = self.traj.segment_at(self.tau)
        if seg != self.segment:
            self.segment = seg
            s = self.traj.segments[seg]
            self._pending.append(("segment", f"{seg + 1} {s.name} ({s.move}) at {self.tau:.3f} s", self._now))
        while self._next_event < len(self._events) and self._events[self._next_event][0] <= self.tau + 1e-9:
            t, k, action = self._events[self._next_event]
            wp = self.plan.task.waypoints[k]
            self._pending.append((action, f"{wp.name}" + (f" {wp.object}" if wp.object else ""), self._now))
            self._next_event += 1
        if self.tau >= self.traj.duration and self.state == "running":
            self.state = "done"
            self._pending.append(("task done", f"{self.traj.duration:.2f} s", self._now))

    # ------------------------------------------------------------------ watching
    def poll(self) -> str:
        """Deliver pending events; a Stop or a lost link ends the task (the link brakes or holds
        by itself). Returns the state. (A disable without Stop only freezes the task time: the
        task goes on when motion is enabled again.)"""
        if self.state in ("running", "paused"):
            if self.link.stopped:
                self.abort("Stop")
            elif self.link.link == "lost":
                self.abort("link lost")
        self.flush()
        return self.state

    def run_until_done(self, timeout: float | None = None, poll: float = 0.02) -> str:
        """Wait (this thread) until done and at rest, stopped, or timeout; returns the state."""
        t_end = None if timeout is None else time.monotonic() + timeout
        while True:
            state = self.poll()
            if state == "done" and self.link.shaper.at_rest:
                break
            if state == "stopped":
                break
            if t_end is not None and time.monotonic() > t_end:
                break
            time.sleep(poll)
        self.flush()
        return self.state
