"""The robot link's charts of the Plots folder: the round trip, and the telemetry a robot reports.

`LatencyChart(server, folder)` adds one uPlot chart ("latency"); `sample(now, stats)` (the Robot
panel's refresh, in the GUI thread) appends each robot's `RobotStatus.latency` and sends the
last `WINDOW_S` seconds. A robot that acknowledges nothing draws no line.

`TelemetryChart(server, folder, robot, kind, unit, names)`: one per-joint series a linked robot
reports in its measured state (`temperature`, `effort`), one line per joint, made when the robot
first sends it; `sample(now, values)` the same way.
"""

from __future__ import annotations

import collections

import numpy as np
import viser

from .plots import PALETTE

WINDOW_S = 60.0
COLORS = ("#2f7ed8", "#e08a3a", "#3aa657", "#c03030")


class _WindowChart:
    """A uPlot chart of the last WINDOW_S seconds of rows (time, values...) in the Plots folder."""

    def __init__(self, server: viser.ViserServer, folder: viser.GuiFolderHandle, title: str, series: list[dict]):
        self.t0: float | None = None
        self.rows: collections.deque = collections.deque()
        with folder:
            self.handle = server.gui.add_uplot(data=tuple(np.zeros(1) for _ in series), series=tuple(series),
                                               title=title, aspect=1.6, legend={"live": False},
                                               scales={"x": {"time": False}})

    def _push(self, now: float, values: list) -> None:
        if self.t0 is None:
            self.t0 = now
        t = now - self.t0
        self.rows.append([t, *values])
        while self.rows and self.rows[0][0] < t - WINDOW_S:
            self.rows.popleft()
        a = np.array(self.rows, dtype=float)
        self.handle.data = tuple(a[:, k].copy() for k in range(a.shape[1]))

    def remove(self) -> None:
        try:
            self.handle.remove()
        except Exception:
            pass


class LatencyChart(_WindowChart):
    def __init__(self, server: viser.ViserServer, folder: viser.GuiFolderHandle, robots: list[str]):
        self.robots = list(robots)
        series = [{"label": "t (s)"}]
        for i, name in enumerate(self.robots):
            series.append({"label": f"{name} median (ms)", "stroke": COLORS[i % len(COLORS)], "width": 1.5})
            series.append({"label": f"{name} p95 (ms)", "stroke": COLORS[i % len(COLORS)], "width": 1.0,
                           "dash": (4.0, 3.0)})
        super().__init__(server, folder, "latency (round trip, ms)", series)

    def sample(self, now: float, stats: dict) -> None:
        """`stats`: robot -> RobotStatus.latency (None: unknown)."""
        row = []
        for name in self.robots:
            lat = stats.get(name)
            row += [np.nan, np.nan] if not lat else [lat["median"] * 1000.0, lat["p95"] * 1000.0]
        self._push(now, row)


class TelemetryChart(_WindowChart):
    """One measured per-joint quantity of a linked robot over the last WINDOW_S seconds."""

    def __init__(self, server: viser.ViserServer, folder: viser.GuiFolderHandle, robot: str, kind: str, unit: str, names: list[str]):
        self.kind = kind
        self.n = len(names)
        series = [{"label": "t (s)"}] + [{"label": f"{nm} ({unit})", "stroke": PALETTE[i % len(PALETTE)], "width": 1.5}
                                         for i, nm in enumerate(names)]
        super().__init__(server, folder, f"{robot} {kind} ({unit})", series)

    def sample(self, now: float, values) -> None:
        """`values`: the joints' latest values (None: not sent this time, drawn as a gap)."""
        v = np.full(self.n, np.nan) if values is None else np.asarray(values, dtype=float).reshape(-1)[:self.n]
        self._push(now, [*v.tolist(), *([np.nan] * (self.n - v.size))])
