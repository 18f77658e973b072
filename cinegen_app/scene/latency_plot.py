"""The latency chart of the Plots folder: each linked robot's round trip (median and p95, ms) over time.

`LatencyChart(server, folder)` adds one uPlot chart ("latency"); `sample(now, stats)` (the Robot
panel's refresh, in the GUI thread) appends each robot's `RobotStatus.latency` and sends the
last `WINDOW_S` seconds. A robot that acknowledges nothing draws no line.
"""

from __future__ import annotations

import collections

import numpy as np

WINDOW_S = 60.0
COLORS = ("#2f7ed8", "#e08a3a", "#3aa657", "#c03030")


class LatencyChart:
    def __init__(self, server, folder, robots: list[str]):
        self.robots = list(robots)
        self.t0: float | None = None
        self.rows: collections.deque = collections.deque()
        series = [{"label": "t (s)"}]
        for i, name in enumerate(self.robots):
            series.append({"label": f"{name} median (ms)", "stroke": COLORS[i % len(COLORS)], "width": 1.5})
            series.append({"label": f"{name} p95 (ms)", "stroke": COLORS[i % len(COLORS)], "width": 1.0,
                           "dash": (4.0, 3.0)})
        with folder:
            self.handle = server.gui.add_uplot(data=tuple(np.zeros(1) for _ in series), series=tuple(series),
                                               title="latency (round trip, ms)", aspect=1.6,
                                               legend={"live": False}, scales={"x": {"time": False}})

    def sample(self, now: float, stats: dict) -> None:
        """`stats`: robot -> RobotStatus.latency (None: unknown)."""
        if self.t0 is None:
            self.t0 = now
        row = [now - self.t0]
        for name in self.robots:
            lat = stats.get(name)
            row += [np.nan, np.nan] if not lat else [lat["median"] * 1000.0, lat["p95"] * 1000.0]
        self.rows.append(row)
        while self.rows and self.rows[0][0] < row[0] - WINDOW_S:
            self.rows.popleft()
        a = np.array(self.rows, dtype=float)
        self.handle.data = tuple(a[:, k].copy() for k in range(a.shape[1]))

    def remove(self) -> None:
        try:
            self.handle.remove()
        except Exception:
            pass
