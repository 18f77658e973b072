"""A clock whose time moves only when a test moves it (tests/ is on sys.path: pyproject.toml pythonpath).

`FakeClock` is the clock of `Engine(clock=...)` (an object with `now`, `perf`, `event`) and,
called, the `clock` callable of `RobotLink` and `SimDriver`. Time is a number, `t`, that moves
only in `advance(dt)`. Threads wait on it: in `sleep(dt)` (a solver that takes dt s) or in the
`wait(timeout)` of one of its events (`event()`: the engine thread's wake-up). `advance` runs the
world as a discrete event simulation: it waits until every other thread that ever waited on the
clock is waiting again (or has ended), moves time to the earliest of their deadlines (or to its
own end), lets the threads due run, and again, until its end. So a thread paced by this clock
runs the same ticks at the same instants whatever the load of the machine.

Written by hand: the simulation has to wake threads blocked in the code under test (threading
primitives), which no time-freezing library does (freezegun and time-machine patch the clock but
leave waits real).
"""

from __future__ import annotations

import math
import threading
import time

#: A thread released by the clock is given this long (real seconds) to wait on the clock again
#: before `advance` gives up (a thread stuck elsewhere is an error of the test, not a slow machine).
SETTLE_LIMIT_S = 60.0


class FakeEvent:
    """threading.Event's interface, its `wait(timeout)` counting in the clock's seconds."""

    def __init__(self, clock: FakeClock):
        self._clock = clock
        self._flag = False

    def is_set(self) -> bool:
        return self._flag

    def set(self) -> None:
        with self._clock._cond:
            self._flag = True
            self._clock._cond.notify_all()

    def clear(self) -> None:
        with self._clock._cond:
            self._flag = False

    def wait(self, timeout: float | None = None) -> bool:
        return self._clock._block(self, math.inf if timeout is None else self._clock.t + max(0.0, timeout))


class FakeClock:
    """Monotonic seconds that move only in `advance` (see the module)."""

    def __init__(self, start: float = 1000.0):
        self.t = float(start)
        self._cond = threading.Condition()
        self._asleep: dict[threading.Thread, tuple[float, FakeEvent | None]] = {}
        self._threads: set[threading.Thread] = set()  # every thread that waited on this clock
        self._free = False

    # -- reading the time (Engine: now, perf; RobotLink, SimDriver: the clock called) ----------
    def now(self) -> float:
        return self.t

    perf = now
    __call__ = now

    def event(self) -> FakeEvent:
        return FakeEvent(self)

    # -- waiting on it (the threads under test) ---------------------------------------------
    def sleep(self, seconds: float) -> None:
        """Block the calling thread for `seconds` of this clock (a step that takes that long)."""
        self._block(None, self.t + seconds)

    def _block(self, event: FakeEvent | None, deadline: float) -> bool:
        me = threading.current_thread()
        with self._cond:
            self._threads.add(me)
            try:
                while True:
                    if event is not None and event._flag:
                        return True
                    if self.t >= deadline:
                        return False
                    if self._free and deadline < math.inf:
                        self.t = deadline  # free running: time jumps to the deadline
                        return False
                    self._asleep[me] = (deadline, event)
                    self._cond.notify_all()  # an `advance` may be waiting for this thread
                    self._cond.wait()
            finally:
                self._asleep.pop(me, None)

    # -- moving it (the test) ---------------------------------------------------------------
    def advance(self, seconds: float) -> None:
        """Move time on by `seconds`, every thread waiting on the clock running its part of it
        (in the order of their deadlines); returns with them all waiting again."""
        if seconds < 0:
            raise ValueError(f"time only moves forward, not by {seconds}")
        end = self.t + seconds
        with self._cond:
            while True:
                self._settle_locked()
                me = threading.current_thread()
                due = min((d for th, (d, _) in self._asleep.items() if th is not me), default=math.inf)
                if due > end:
                    self.t = max(self.t, end)
                    return
                self.t = due
                self._cond.notify_all()

    def await_sleepers(self, n: int = 1) -> None:
        """Return once `n` threads besides the caller wait on the clock (a thread just started
        has joined the simulation); AssertionError after SETTLE_LIMIT_S real seconds."""
        with self._cond:
            me = threading.current_thread()
            if not self._cond.wait_for(lambda: sum(1 for th in self._asleep if th is not me
                                                   and self._quiet(th)) >= n, SETTLE_LIMIT_S):
                raise AssertionError(f"{n} thread(s) never waited on the fake clock")

    def close(self) -> None:
        """From now on time runs free: every wait ends at its deadline at once (time jumps
        there). Before stopping an engine whose thread may be inside `sleep`, so that it ends."""
        with self._cond:
            self._free = True
            self._cond.notify_all()

    def _quiet(self, th: threading.Thread) -> bool:  # caller holds the condition
        entry = self._asleep.get(th)
        if entry is None:
            return False
        deadline, event = entry
        return deadline > self.t and not (event is not None and event._flag)

    def _settle_locked(self) -> None:
        """Wait until every other thread of the clock waits on it again (not yet due) or has
        ended (caller holds the condition)."""
        me = threading.current_thread()
        limit = time.monotonic() + SETTLE_LIMIT_S
        while True:
            self._threads = {th for th in self._threads if th.is_alive() or th in self._asleep}
            busy = [th for th in self._threads if th is not me and th.is_alive() and not self._quiet(th)]
            if not busy:
                return
            if time.monotonic() > limit:
                raise AssertionError(f"thread(s) {[th.name for th in busy]} never came back to the fake clock")
            # woken when a thread waits again; the timeout only notices a thread that ended
            self._cond.wait(0.05)
