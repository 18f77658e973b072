"""Time laws and joint paths of a task's segments, and the trajectory they sum to (pure numpy).

A segment is a joint path p(s), s in [0, 1] (a straight line in joint space, or a cubic spline
through IK solutions), run by a time law s(t): an asymmetric trapezoid (ramp up for `t1`, cruise
at `v`, ramp down for `t2`). The trajectory is the sum of the segments' increments,

    q(t) = q_start + sum_k (p_k(s_k(t)) - p_k(0)),

so consecutive segments run one after the other, and where a waypoint is blended the next
segment starts its ramp up while the previous one ramps down over the same time: the velocity
goes from one segment's cruise to the next one's as a convex combination, never above either,
and the accelerations add (each blended segment is planned with half the acceleration).

Written by hand: per-segment trapezoids are the robot link shaper's rules (bang-bang
acceleration, velocity cap) applied to the path parameter; ruckig's free version plans single
moves only (no waypoint chains), and toppra is in maintenance.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.interpolate import CubicSpline

__all__ = ["TimeLaw", "time_law", "LinePath", "SplinePath", "Segment", "Trajectory"]


@dataclass
class TimeLaw:
    """s(t) on [0, duration]: ramp up for t1 (s'' = v/t1), cruise at v, ramp down for t2."""

    v: float
    t1: float
    t2: float
    tc: float

    @property
    def duration(self) -> float:
        return self.t1 + self.tc + self.t2

    def __call__(self, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(s, s', s'') at the times t (clamped to [0, duration]: 0 before, 1 after)."""
        t = np.asarray(t, dtype=float)
        v, t1, t2, tc = self.v, self.t1, self.t2, self.tc
        T = self.duration
        a1 = v / t1 if t1 > 0 else 0.0
        a2 = v / t2 if t2 > 0 else 0.0
        s = np.empty_like(t)
        sd = np.empty_like(t)
        sdd = np.zeros_like(t)
        up = t < t1
        cruise = (t >= t1) & (t < t1 + tc)
        down = (t >= t1 + tc) & (t < T)
        after = t >= T
        before = t <= 0
        s[up] = 0.5 * a1 * t[up] ** 2
        sd[up] = a1 * t[up]
        sdd[up] = a1
        s[cruise] = 0.5 * v * t1 + v * (t[cruise] - t1)
        sd[cruise] = v
        r = T - t[down]
        s[down] = 1.0 - 0.5 * a2 * r ** 2
        sd[down] = a2 * r
        sdd[down] = -a2
        s[after], sd[after], sdd[after] = 1.0, 0.0, 0.0
        s[before], sd[before], sdd[before] = 0.0, 0.0, 0.0
        return s, sd, sdd


def time_law(vmax: float, amax: float, t1_min: float = 0.0, t2_min: float = 0.0) -> TimeLaw:
    """The fastest trapezoid over s = 0..1 with s' <= vmax, |s''| <= amax, the ramps at least
    t1_min / t2_min long (a blend ramps over a given time). Closed form: T = 1/v + v/amax with
    v = min(vmax, sqrt(amax)) when no ramp is forced."""
    if not (vmax > 0 and amax > 0 and math.isfinite(vmax) and math.isfinite(amax)):
        return TimeLaw(1.0, 0.0, 0.0, 0.0)  # a segment that does not move (p' = 0): instantaneous
    v = min(vmax, math.sqrt(amax))
    t1 = max(v / amax, t1_min)
    t2 = max(v / amax, t2_min)
    v = min(v, 2.0 / (t1 + t2))
    tc = max(0.0, 1.0 / v - 0.5 * (t1 + t2))
    return TimeLaw(v, t1, t2, tc)


class LinePath:
    """p(s) = qa + s (qb - qa): a joint move."""

    def __init__(self, qa, qb):
        self.qa = np.asarray(qa, dtype=float).copy()
        self.qb = np.asarray(qb, dtype=float).copy()
        self.dq = self.qb - self.qa

    def __call__(self, s, nu: int = 0) -> np.ndarray:
        s = np.asarray(s, dtype=float)[..., None]
        if nu == 0:
            return self.qa + s * self.dq
        if nu == 1:
            return np.broadcast_to(self.dq, s.shape[:-1] + self.dq.shape).copy()
        return np.zeros(s.shape[:-1] + self.dq.shape)

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(max |p'|, max |p''|) per joint over s in [0, 1]."""
        return np.abs(self.dq), np.zeros_like(self.dq)


class SplinePath:
    """A cubic spline through joint values Q[k] at s[k] (IK solutions along a line, or a
    closed-loop robot's joint move), passing exactly through the first and last."""

    def __init__(self, s, Q):
        self.s = np.asarray(s, dtype=float)
        self.Q = np.asarray(Q, dtype=float)
        self.spline = CubicSpline(self.s, self.Q, axis=0, bc_type="natural" if len(self.s) < 4 else "not-a-knot")
        self.qa, self.qb = self.Q[0].copy(), self.Q[-1].copy()
        ss = np.linspace(0.0, 1.0, max(200, 8 * len(self.s)))
        self._d1 = np.abs(self.spline(ss, 1)).max(axis=0)
        self._d2 = np.abs(self.spline(ss, 2)).max(axis=0)

    def __call__(self, s, nu: int = 0) -> np.ndarray:
        s = np.clip(np.asarray(s, dtype=float), 0.0, 1.0)
        out = self.spline(s, nu)
        if nu == 0:  # exactly the end values at the ends
            out = np.where((s == 0.0)[..., None], self.qa, out)
            out = np.where((s == 1.0)[..., None], self.qb, out)
        return out

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        return self._d1, self._d2


@dataclass
class Segment:
    """One move into waypoint `waypoint` (index in the task), starting at `t0` (s of the task)."""

    waypoint: int
    name: str
    move: str  # joint | line | approach
    path: object
    law: TimeLaw
    t0: float = 0.0
    blended: bool = False  # the robot does not stop at its end (the next segment starts during its ramp down)
    speed: float = 1.0
    line: tuple | None = None  # (node, start xyz, end xyz) in m for a line move
    notes: list[str] = field(default_factory=list)

    @property
    def t1(self) -> float:
        return self.t0 + self.law.duration


def law_for(path, vmax, amax, speed: float, blended_in: bool, blended_out: bool,
            t1_min: float = 0.0, t2_min: float = 0.0) -> TimeLaw:
    """The time law keeping |q'| <= speed vmax and |q''| <= speed amax on this path: a joint
    move uses the whole acceleration (q'' = p' s''), a curved path half for s'' and half for
    p'' s'^2; a blended end halves it again (two segments accelerate at once there)."""
    d1, d2 = path.bounds()
    v, a = speed * np.asarray(vmax), speed * np.asarray(amax)
    if blended_in or blended_out:
        a = 0.5 * a
    moving = d1 > 1e-12
    if not moving.any():
        return time_law(0.0, 0.0)
    curved = bool(np.any(d2 > 1e-12))
    share = 0.5 if curved else 1.0
    sv = float(np.min(v[moving] / d1[moving]))
    sa = float(np.min(share * a[moving] / d1[moving]))
    if curved:
        c = d2 > 1e-12
        sv = min(sv, float(np.sqrt(np.min(0.5 * a[c] / d2[c]))))
    return time_law(sv, sa, t1_min, t2_min)


class Trajectory:
    """The task's joint trajectory: segments on one time axis, plus events (grasp, release, wait)."""

    def __init__(self, q_start, segments: list[Segment], events: list[tuple[float, int, str]], duration: float):
        self.q_start = np.asarray(q_start, dtype=float).copy()
        self.segments = segments
        self.events = events  # (t, waypoint index, action)
        self.duration = float(duration)

    def sample(self, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q, q', q'') at the times t (arrays (len(t), n))."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        n = self.q_start.size
        q = np.broadcast_to(self.q_start, (t.size, n)).copy()
        qd = np.zeros((t.size, n))
        qdd = np.zeros((t.size, n))
        for seg in self.segments:
            s, sd, sdd = seg.law(t - seg.t0)
            if seg.law.duration == 0.0:
                s = (t >= seg.t0).astype(float)
            q += seg.path(s) - seg.path.qa
            live = (sd != 0) | (sdd != 0)
            if live.any():
                p1 = seg.path(s[live], 1)
                qd[live] += p1 * sd[live, None]
                qdd[live] += p1 * sdd[live, None] + seg.path(s[live], 2) * (sd[live, None] ** 2)
        return q, qd, qdd

    def segment_at(self, t: float) -> int:
        """Index of the segment running at t (the last started one), -1 before the first."""
        k = -1
        for i, seg in enumerate(self.segments):
            if seg.t0 <= t:
                k = i
        return k

    def times(self, rate: float) -> np.ndarray:
        """Sample times at `rate` Hz from 0 to the end (the end included)."""
        n = int(math.floor(self.duration * rate + 1e-9))
        t = np.arange(n + 1) / rate
        return t if t[-1] >= self.duration - 1e-12 else np.append(t, self.duration)
