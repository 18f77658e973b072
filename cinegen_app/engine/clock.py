"""The engine's clock: what `Engine(clock=...)` accepts, and the real one it uses by default."""

from __future__ import annotations

import threading
import time
from typing import Any

__all__ = ["RealClock", "clock_parts"]


class RealClock:
    """The default clock: `now()` time.monotonic, durations by `perf()` time.perf_counter, the
    thread's waits on a threading.Event from `event()` (another clock's event counts its own s)."""

    now = staticmethod(time.monotonic)
    perf = staticmethod(time.perf_counter)
    event = threading.Event


def clock_parts(clock: Any) -> tuple[Any, Any, Any]:
    """(now, perf, event factory) of `Engine(clock=...)`: None: `RealClock`; a callable (monotonic
    s): now and perf, real waits; an object: its now(), perf() (default now), event() (default
    threading.Event)."""
    if clock is None:
        return RealClock.now, RealClock.perf, RealClock.event
    now = getattr(clock, "now", None)
    if now is None:
        if not callable(clock):
            raise TypeError(f"clock must be a callable or have now(), got {clock!r}")
        return clock, clock, threading.Event
    return now, getattr(clock, "perf", now), getattr(clock, "event", threading.Event)
