"""The driver interface: stream joint commands out, hold the latest measured joint state."""

from __future__ import annotations

import logging
import threading
import time
from typing import Callable

from ..latency import LatencyMeter
from ..messages import JointState
from ..prediction import CommandHistory

__all__ = ["Driver"]

log = logging.getLogger("cinegen.robot")


class Driver:
    """A connection to one robot. Knows nothing of the solver or the GUI.

    Subclasses implement `start`, `send`, `close` and call `_set_measured` (from any thread) when a
    valid state arrives; `_bad` counts and reports an invalid one. A vendor driver is one subclass.
    """

    name = "driver"

    def __init__(self):
        self._lock = threading.Lock()
        self._measured: JointState | None = None
        self.bad_messages = 0
        self.last_bad = ""
        self._event_sink: Callable[[str, str], None] | None = None
        self._bad_logged_at = -1e9
        self._bad_since_log = 0
        #: round trips measured from the states' `ack` (subclasses call `_sent` for each command)
        self.round_trip = LatencyMeter()
        #: the commands sent, for the predicted robot (prediction.py)
        self.history = CommandHistory()

    # ------------------------------------------------------------------ the interface
    def start(self) -> None:
        """Open the connection (raise a clear error if it cannot be opened)."""
        raise NotImplementedError

    def send(self, stamp: float, names: list[str], position, velocity) -> None:
        """Stream one command: Unix time `stamp`, joint names, SI positions and velocities."""
        raise NotImplementedError

    def measured(self) -> JointState | None:
        """The latest valid measured state (its `received` is the local arrival time), or None."""
        with self._lock:
            return self._measured

    def close(self) -> None:
        """Release the connection; safe to call twice."""

    # ------------------------------------------------------------------ helpers for subclasses
    def set_event_sink(self, sink: Callable[[str, str], None] | None) -> None:
        """Where the driver reports its own events (kind, detail), e.g. a second commander."""
        self._event_sink = sink

    def _event(self, kind: str, detail: str) -> None:
        if self._event_sink is not None:
            self._event_sink(kind, detail)

    def _sent(self, seq: int, t: float, position=None) -> None:
        """A command `seq` left at local Unix time `t` (for the round trip of its ack and the
        predicted robot)."""
        self.round_trip.sent(seq, t)
        if position is not None:
            self.history.sent(seq, t, position)

    def _set_measured(self, state: JointState) -> None:
        self.round_trip.acked(state.ack, state.received)
        with self._lock:
            self._measured = state

    def _bad(self, detail: str) -> None:
        """Count an ignored message; log at most once a second with what was wrong."""
        with self._lock:
            self.bad_messages += 1
            self.last_bad = detail
            self._bad_since_log += 1
            now = time.monotonic()
            if now - self._bad_logged_at < 1.0:
                return
            count, self._bad_since_log, self._bad_logged_at = self._bad_since_log, 0, now
        log.warning("%s driver: ignored %d bad state message(s); last: %s", self.name, count, detail)

    def info(self) -> dict:
        """Driver-specific status for the Robot panel (counts, peers...)."""
        return {}
