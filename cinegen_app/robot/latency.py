"""Round-trip latency of a robot link, measured from the robot's `ack` (the seq of the last
command it has applied): the time from sending a command to receiving the first state that
acknowledges it. Zenoh does not time round trips itself; this is the application's own clock.

Written by hand (a sliding window of samples; numpy gives the median and the 95th percentile).
"""

from __future__ import annotations

import collections
import threading

import numpy as np

__all__ = ["LatencyMeter", "WINDOW"]

#: the statistics are over the samples of the last WINDOW seconds
WINDOW = 5.0
#: commands remembered for their ack (10 s at 400 Hz)
SENT_KEPT = 4000


class LatencyMeter:
    """`sent(seq, t)` for every command, `acked(ack, t)` for every state; `stats()`."""

    def __init__(self, window: float = WINDOW):
        self.window = float(window)
        self._sent: collections.OrderedDict[int, float] = collections.OrderedDict()
        self._samples: collections.deque[tuple[float, float]] = collections.deque()
        self._last_ack: int | None = None
        self._lock = threading.Lock()
        self.acks_seen = False

    def sent(self, seq: int, t: float) -> None:
        with self._lock:
            self._sent[int(seq)] = float(t)
            while len(self._sent) > SENT_KEPT:
                self._sent.popitem(last=False)

    def acked(self, ack: int | None, t: float) -> float | None:
        """A state arrived at `t` acknowledging command `ack`; the new round trip (s) or None
        (no ack, the same ack as before, or a command this meter never saw)."""
        if ack is None:
            return None
        with self._lock:
            self.acks_seen = True
            if ack == self._last_ack:
                return None
            self._last_ack = ack
            t0 = self._sent.get(int(ack))
            if t0 is None or t < t0:
                return None
            rtt = t - t0
            self._samples.append((t, rtt))
            self._prune(t)
            return rtt

    def _prune(self, now: float) -> None:
        # keep the last window, but never fewer than the last 10 samples (a pause keeps the figure)
        while len(self._samples) > 10 and self._samples[0][0] < now - self.window:
            self._samples.popleft()

    def stats(self) -> dict | None:
        """{"median", "p95", "last", "samples", "at"} in s over the window, or None (no sample yet)."""
        with self._lock:
            if not self._samples:
                return None
            a = np.array([r for _, r in self._samples])
            return {"median": float(np.median(a)), "p95": float(np.percentile(a, 95)),
                    "last": float(a[-1]), "samples": int(a.size), "at": self._samples[-1][0]}
