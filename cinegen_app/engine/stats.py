"""The engine's statistics: tick and solve times, missed deadlines, errors, the adaptive tick rate (and settle_gc)."""

from __future__ import annotations

import collections
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

#: Rolling window (ticks) for the step-time and rate statistics.
STATS_WINDOW = 1000
#: The engine reports "idle" when no solver step ran for this long, s.
IDLE_AFTER_S = 0.5
#: Adaptive rate: every `engine.ADAPT_EVERY_S` the share of deadlines missed *by the engine's own
#: work* since the last check decides: above ADAPT_HIGH the tick rate drops by ADAPT_DOWN (not
#: below MIN_RATE_HZ), below ADAPT_LOW it climbs back by ADAPT_UP toward the requested rate. A miss
#: counts when the tick's work (step and rehearsal) took more than ADAPT_SLOW_TICK of its period;
#: a short tick that missed because the thread woke late (the machine's scheduling delay, another
#: thread holding the interpreter lock) would miss at any rate, and lowering the rate would only
#: halve the robot's rate for nothing. Every miss is still counted and shown.
ADAPT_HIGH = 0.05
ADAPT_LOW = 0.005
ADAPT_DOWN = 0.8
ADAPT_UP = 1.1
MIN_RATE_HZ = 50.0
ADAPT_SLOW_TICK = 0.5


@dataclass(frozen=True)
class EngineStats:
    """The engine's statistics (`Engine.stats`): timing over the last STATS_WINDOW ticks."""

    rate_hz: float  # measured tick rate
    target_rate_hz: float
    step_median_us: float  # whole ticks
    step_p99_us: float
    solve_median_us: float  # solver steps only
    solve_p99_us: float
    tick_count: int  # ticks in the step_* window
    solve_count: int  # solver steps in the solve_* window
    idle: bool  # no solver step for IDLE_AFTER_S (nothing to solve)
    missed: int  # missed deadlines (not counted during STARTUP_GRACE_S)
    errors: int
    last_error: str | None
    ticks: int  # since creation
    steps: int
    status: str | None  # of the last solver result
    loop_error: float | None
    target_error: float | None
    running: bool
    missed_rate: float = 0.0  # share of the last STATS_WINDOW thread ticks that missed their deadline
    # the part of missed_rate whose tick was short (start to end at most ADAPT_SLOW_TICK of the
    # period): the thread woke late (the machine or another thread was busy), not a heavy tick
    missed_late_rate: float = 0.0
    rate_now_hz: float = 0.0  # the adaptive tick rate in use (target_rate_hz when it holds)
    rehearsals: int = 0  # rehearsed steps (not in the solve_* figures)
    compiled: bool = True  # the solver runs compiled (False: plain Python while the kernels compile)


def adapt_rate(rate_now: float, rate: float, counted: int, missed: int) -> float:
    """The next tick rate from the share of deadlines missed (`missed` of `counted`, the misses of
    slow ticks: see ADAPT_SLOW_TICK) since the last check: lower when above ADAPT_HIGH, back
    toward the requested `rate` below ADAPT_LOW."""
    share = missed / counted if counted else 0.0
    if share > ADAPT_HIGH:
        return max(min(rate, MIN_RATE_HZ), rate_now * ADAPT_DOWN)
    if share < ADAPT_LOW and rate_now < rate:
        return min(rate, rate_now * ADAPT_UP)
    return rate_now


class TickRecord:
    """The engine's running counts and rolling timing windows. Not locked itself: the engine
    calls it with its state lock held, and `copy()` gives a snapshot to summarise outside it."""

    def __init__(self) -> None:
        self.step_times: collections.deque[float] = collections.deque(maxlen=STATS_WINDOW)
        self.solve_times: collections.deque[float] = collections.deque(maxlen=STATS_WINDOW)
        self.tick_stamps: collections.deque[float] = collections.deque(maxlen=STATS_WINDOW)
        # per thread tick checked against its deadline (after the grace period): missed or not,
        # and missed although its own work was short (it woke late)
        self.missed_flags: collections.deque[bool] = collections.deque(maxlen=STATS_WINDOW)
        self.late_flags: collections.deque[bool] = collections.deque(maxlen=STATS_WINDOW)
        self.ticks = 0
        self.steps = 0
        self.missed = 0
        self.rehearsals = 0
        self.errors = 0
        self.last_error: str | None = None
        self.last_step_at: float | None = None  # the engine clock's time of the latest solver step
        self.compiled = True  # the solver runs compiled (False: plain Python while it compiles)

    def tick(self, dt: float, at: float) -> None:
        """A tick took `dt` s (whole tick, solved or not) and ended at `at` (the engine's clock)."""
        self.ticks += 1
        self.step_times.append(dt)
        self.tick_stamps.append(at)

    def solve(self, dt: float, at: float) -> None:
        """A solver step took `dt` s and ended at `at` (the engine's clock)."""
        self.steps += 1
        self.solve_times.append(dt)
        self.last_step_at = at

    def deadline(self, missed: bool, woke_late: bool = False) -> None:
        """A thread tick was checked against its deadline (outside the start-up grace); `woke_late`:
        it missed although its own work was short (see ADAPT_SLOW_TICK)."""
        self.missed_flags.append(missed)
        self.late_flags.append(missed and woke_late)
        if missed:
            self.missed += 1

    def error(self, msg: str) -> None:
        self.errors += 1
        self.last_error = msg

    def reset_timing(self) -> None:
        """Forget the timing windows and missed deadlines; the counters are kept."""
        self.step_times.clear()
        self.solve_times.clear()
        self.tick_stamps.clear()
        self.missed = 0
        self.missed_flags.clear()
        self.late_flags.clear()
        self.last_step_at = None

    def copy(self) -> TickRecord:
        out = TickRecord.__new__(TickRecord)
        out.__dict__.update(self.__dict__)
        for k in ("step_times", "solve_times", "tick_stamps", "missed_flags", "late_flags"):
            setattr(out, k, list(getattr(self, k)))
        return out

    def summary(self, *, rate: float, rate_now: float, result: Any, running: bool,
                now: float | None = None) -> EngineStats:
        """The statistics of this record (a `copy()`; medians and percentiles cost time) at `now`
        (the clock the record was stamped by; None: time.monotonic())."""
        times = np.array(self.step_times) if self.step_times else np.zeros(0)
        solves = np.array(self.solve_times) if self.solve_times else np.zeros(0)
        stamps, flags, late = self.tick_stamps, self.missed_flags, self.late_flags
        if now is None:
            now = time.monotonic()
        idle = self.last_step_at is None or now - self.last_step_at > IDLE_AFTER_S
        measured = 0.0
        if len(stamps) >= 2 and stamps[-1] > stamps[0]:
            measured = (len(stamps) - 1) / (stamps[-1] - stamps[0])

        def us(x: np.ndarray, pct: float | None = None) -> float:
            if not x.size:
                return 0.0
            return float((np.median(x) if pct is None else np.percentile(x, pct)) * 1e6)
        return EngineStats(
            rate_hz=measured, target_rate_hz=rate, rate_now_hz=rate_now,
            step_median_us=us(times), step_p99_us=us(times, 99),
            solve_median_us=us(solves), solve_p99_us=us(solves, 99),
            tick_count=int(times.size), solve_count=int(solves.size), idle=idle,
            missed=self.missed, errors=self.errors, last_error=self.last_error, ticks=self.ticks,
            steps=self.steps, status=getattr(result, "status", None),
            loop_error=_float(getattr(result, "loop_error", None)),
            target_error=_float(getattr(result, "target_error", None)), running=running,
            missed_rate=sum(flags) / len(flags) if flags else 0.0,
            missed_late_rate=sum(late) / len(late) if late else 0.0, rehearsals=self.rehearsals,
            compiled=getattr(self, "compiled", True))


def _float(x: Any) -> float | None:
    if x is None:
        return None
    try:
        return float(x)
    except (TypeError, ValueError):
        try:
            return float(np.linalg.norm(np.asarray(x, dtype=float)))
        except Exception:
            return None


def settle_gc() -> None:
    """Collect once and freeze what start-up built (robots, meshes, the viser scene, numba's
    dispatchers; in an engine process, its kinematics and solver): the garbage collector's full
    collections then scan only what came later. A full collection over everything took 15-45 ms
    here, holding the GIL, so every one cost the engine ~10-20 of its 2 ms deadlines."""
    import gc
    gc.collect()
    gc.freeze()
