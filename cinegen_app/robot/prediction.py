"""The predicted robot: where the measured robot will be once the commands already sent have
arrived and been applied.

`CommandHistory` keeps the commands sent (seq, local send time, position). `predict` starts
from the latest measured state (position and velocity) and replays through a `Shaper` with the
robot's limits the commands the robot had not applied when it produced that state: those after
its `ack`, or, without one, those sent less than one measured round trip before the state
arrived. With neither (no ack, no latency figure), the prediction is the last command sent.
Written by hand (a small replay of our own command stream; no library models it).
"""

from __future__ import annotations

import collections
import threading

import numpy as np

from .shaper import Shaper

__all__ = ["CommandHistory"]

#: commands kept (20 s at 100 Hz): a longer round trip predicts from the last one kept
KEPT = 2000
#: periods of the last command held after the replay (the robot's own tick takes it up)
HOLD = 0  # (the replay ends with the last command applied, as the robot does)


class CommandHistory:
    def __init__(self, keep: int = KEPT):
        self._q: collections.deque = collections.deque(maxlen=keep)
        self._lock = threading.Lock()

    def sent(self, seq: int, t: float, position) -> None:
        with self._lock:
            self._q.append((int(seq), float(t), np.array(position, dtype=float)))

    def in_flight(self, measured, rtt: float | None) -> list[tuple[int, float, np.ndarray]] | None:
        """The commands the measured state had not applied yet (oldest first), or None when it
        cannot say (no ack and no round trip)."""
        with self._lock:
            items = list(self._q)
        if measured.ack is not None and any(s == measured.ack for s, _, _ in items):
            return [x for x in items if x[0] > measured.ack]
        if rtt is not None:
            return [x for x in items if x[1] > measured.received - rtt]
        return None

    def last(self) -> np.ndarray | None:
        with self._lock:
            return None if not self._q else self._q[-1][2].copy()

    def predict(self, measured, limits, rtt: float | None = None) -> np.ndarray | None:
        """The predicted joints (SI, limits order), or None without a measured state."""
        path = self.predict_path(measured, limits, rtt)
        return None if path is None else path[-1]

    def predict_path(self, measured, limits, rtt: float | None = None) -> list[np.ndarray] | None:
        """The joints from the measured state to the prediction, one per replayed command (the
        path the robot will follow over the next round trip), or None without a measured state."""
        if measured is None:
            return None
        here = np.asarray(measured.position, dtype=float).copy()
        cmds = self.in_flight(measured, rtt)
        if cmds is None:
            last = self.last()
            return [here] if last is None else [here, last]
        if not cmds:
            return [here]
        sh = Shaper(limits.vmax, limits.amax, limits.lower, limits.upper,
                    np.clip(measured.position, limits.lower, limits.upper))
        sh.velocity = np.clip(np.asarray(measured.velocity, dtype=float), -limits.vmax, limits.vmax)
        prev_t = None
        path = [here]
        for _, t, pos in cmds:
            dt = 0.01 if prev_t is None else t - prev_t
            prev_t = t
            if dt > 1e-6:
                path.append(sh.step(pos, min(dt, 0.1))[0])
        dt = 0.01 if len(cmds) < 2 else max(1e-3, (cmds[-1][1] - cmds[0][1]) / (len(cmds) - 1))
        for _ in range(HOLD):
            path.append(sh.step(cmds[-1][2], dt)[0])
        return path
