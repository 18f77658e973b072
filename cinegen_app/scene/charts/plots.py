"""The Plots panel: live uPlot charts of a robot's joints, errors, σ_min and engine timing.

`Plots(server, sources)` adds one chart per quantity to the GUI (viser's built-in uPlot,
`server.gui.add_uplot`) and refreshes them from its own thread ("cinegen-plots") a few times a
second. It samples each robot through the small read-only `PlotSource` interface (q, joint
names and limits, the last solver result, the engine statistics): one lock-protected copy per
sample, never a call into the engine thread, so the engine rate is unchanged (see
benchmarks/roundtrip_bench.py --plots).

Samples go into fixed numpy ring buffers (`Ring`); a chart update copies the window in time
order into preallocated arrays and hands viser their views (viser copies what it sends).

Charts (each one has an on/off checkbox, "Plot <name>"):

    joints      joint positions (deg, or mm for prismatic joints) with the limits as dashed lines;
                the measured position as a dotted line when the source has one
    velocities  joint speed in % of its limit (±100 % lines)
    errors      target and loop error (mm)
    sigma       σ_min of the task and its warning threshold
    engine      solver step time (µs, left axis) and engine rate (Hz, right axis)
"""

from __future__ import annotations

import logging
import math
import threading
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Callable, Mapping, Protocol, Sequence, runtime_checkable

import numpy as np

if TYPE_CHECKING:
    import viser

log = logging.getLogger(__name__)

#: How often the charts sample their sources, Hz (velocities are differences of samples).
SAMPLE_HZ = 10.0
#: How often the charts are sent to the browsers, Hz.
PUSH_HZ = 4.0
#: Default rolling window, s.
WINDOW_S = 10.0
#: Longest window the slider offers, s (the ring buffers are sized for it).
MAX_WINDOW_S = 60.0
#: Joint speed limits assumed when the file gives none (rad/s, m/s): plots only.
DEFAULT_SPEED = {"revolute": math.pi, "prismatic": 0.25}
#: σ_min warning threshold as a fraction of its first measured value (the singularity bar's amber).
SIGMA_WARN_FRACTION = 0.3

CHARTS = ("joints", "velocities", "errors", "sigma", "engine")
#: Charts shown by default (the others have their checkbox off until a user turns them on).
DEFAULT_CHARTS = ("joints", "errors", "sigma")
CHART_TITLES = {
    "joints": "Joint positions",
    "velocities": "Joint speed (% of limit)",
    "errors": "Target and loop error (mm)",
    "sigma": "σ_min of the task",
    "engine": "Solver step (µs) and engine rate (Hz)",
}
CHART_LABELS = {"joints": "Plot joints", "velocities": "Plot velocities", "errors": "Plot errors",
                "sigma": "Plot σ_min", "engine": "Plot engine"}
PALETTE = ("#d04a3a", "#3a8fd0", "#4ab04a", "#e0a030", "#9a5ad0", "#30b0b0", "#d05a9a", "#808080",
           "#a06030", "#5060d0")


@runtime_checkable
class PlotSource(Protocol):
    """What the charts read from one robot (every member cheap and thread-safe)."""

    @property
    def q(self) -> np.ndarray:
        """Joint vector, SI (rad, m), in `joint_names` order (a copy)."""

    joint_names: Sequence[str]
    joint_kinds: Sequence[str]  # "revolute" | "prismatic"
    limits: np.ndarray  # (n, 2) SI, ±inf when unlimited
    speed_limits: np.ndarray  # (n,) SI per second

    @property
    def last_result(self) -> Any:
        """The latest solver result (fields target_error_m, loop_error_m, singular_values) or None."""

    @property
    def stats(self) -> Any:
        """Engine statistics (attributes solve_median_us, rate_hz: an `EngineStats`)."""

    def measured_q(self) -> np.ndarray | None:
        """Joint positions measured on a real robot (SI), or None when there is none."""

    def sigma(self) -> tuple[float | None, float | None]:
        """(σ_min of the task, its warning threshold), None when unknown."""


class EngineSource:
    """A `PlotSource` over an `Engine` and its `Robot` (the app's robot view uses this)."""

    def __init__(self, engine, robot, measured: Callable[[], np.ndarray | None] | None = None,
                 sigma: Callable[[], tuple[float | None, float | None]] | None = None):
        self.engine = engine
        joints = list(engine.joints)
        links = [robot.links[j] for j in joints]
        self.joint_names = [ln.joint_name for ln in links]
        self.joint_kinds = ["prismatic" if ln.joint == "prismatic" else "revolute" for ln in links]
        lim = np.array(getattr(engine.kin, "limits", np.tile([-np.inf, np.inf], (len(joints), 1))),
                       dtype=float).reshape(len(joints), 2)
        self.limits = np.where(np.isnan(lim), np.array([-np.inf, np.inf]), lim)
        self.speed_limits = np.array([ln.velocity if ln.velocity else DEFAULT_SPEED[k]
                                      for ln, k in zip(links, self.joint_kinds)], dtype=float)
        self._measured = measured
        self._sigma = sigma
        self._sigma_ref: float | None = None

    @property
    def q(self) -> np.ndarray:
        return self.engine.q

    @property
    def last_result(self) -> Any:
        return self.engine.last_result

    @property
    def stats(self) -> Any:
        return self.engine.stats

    def measured_q(self) -> np.ndarray | None:
        return None if self._measured is None else self._measured()

    def sigma(self) -> tuple[float | None, float | None]:
        if self._sigma is not None:
            return self._sigma()
        sv = getattr(self.engine.last_result, "singular_values", None)
        if sv is None or not np.size(sv):
            return None, None
        smin = float(np.min(sv))
        if self._sigma_ref is None and smin > 0:
            self._sigma_ref = smin
        ref = self._sigma_ref
        return smin, (SIGMA_WARN_FRACTION * ref if ref else None)


class Ring:
    """A fixed ring buffer of (time, channels) samples; `ordered` fills preallocated arrays."""

    def __init__(self, channels: int, capacity: int):
        self.capacity = int(capacity)
        self.t = np.zeros(self.capacity)
        self.y = np.zeros((self.capacity, channels))
        self.n = 0  # samples stored (<= capacity)
        self.head = 0  # next write index
        self._t_out = np.zeros(self.capacity)
        self._y_out = np.zeros((channels, self.capacity))  # one contiguous row per channel

    def push(self, t: float, values: np.ndarray) -> None:
        self.t[self.head] = t
        self.y[self.head] = values
        self.head = (self.head + 1) % self.capacity
        self.n = min(self.n + 1, self.capacity)

    def last(self) -> np.ndarray | None:
        return None if self.n == 0 else self.y[(self.head - 1) % self.capacity]

    def ordered(self, since: float) -> tuple[np.ndarray, np.ndarray]:
        """(t (m,), y (channels, m)) of the samples at t >= since, oldest first: views into
        buffers this ring owns (valid until the next call)."""
        n = self.n
        start = (self.head - n) % self.capacity
        first = self.capacity - start  # samples before the wrap
        if n <= first:
            self._t_out[:n] = self.t[start:start + n]
            self._y_out[:, :n] = self.y[start:start + n].T
        else:
            self._t_out[:first] = self.t[start:]
            self._t_out[first:n] = self.t[:n - first]
            self._y_out[:, :first] = self.y[start:].T
            self._y_out[:, first:n] = self.y[:n - first].T
        k = int(np.searchsorted(self._t_out[:n], since))
        return self._t_out[k:n], self._y_out[:, k:n]


@dataclass
class _Chart:
    name: str
    handle: viser.GuiUplotHandle
    channels: list[int]  # columns of the robot's ring, in series order (after x)
    constants: list[float]  # constant series (limit lines), after the channels
    scale: np.ndarray | None = None  # display factor per channel (SI -> deg / mm)


def _display_factor(kind: str) -> float:
    return 1000.0 if kind == "prismatic" else 180.0 / math.pi


class Plots:
    """The charts of one robot at a time (`select`), sampled and sent from their own thread."""

    def __init__(self, server: viser.ViserServer, sources: Mapping[str, PlotSource] | None = None,
                 folder: viser.GuiFolderHandle | None = None,
                 window_s: float = WINDOW_S, sample_hz: float = SAMPLE_HZ, push_hz: float = PUSH_HZ,
                 charts: Sequence[str] = DEFAULT_CHARTS):
        self.server = server
        self.window_s = float(window_s)
        self.sample_hz = float(sample_hz)
        self.push_hz = float(push_hz)
        unknown = set(charts) - set(CHARTS)
        if unknown:
            raise ValueError(f"unknown charts {sorted(unknown)}; charts: {CHARTS}")
        self.enabled = {name: name in charts for name in CHARTS}
        self._lock = threading.RLock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._sources: dict[str, PlotSource] = {}
        self._selected: str | None = None
        self._ring: Ring | None = None
        self._charts: dict[str, _Chart] = {}
        self._prev: tuple[float, np.ndarray] | None = None
        self._pushed: np.ndarray | None = None  # enabled channels of the last sample pushed
        self._t0 = time.monotonic()
        self.pushes = 0  # chart updates sent (for tests and benchmarks)
        self._const_buf: dict[str, np.ndarray] = {}  # limit lines, one row per constant series
        g = server.gui
        self.folder = folder if folder is not None else g.add_folder("Plots")
        with self.folder:
            self.gui_robot = g.add_dropdown("Plot robot", ["–"], initial_value="–", visible=False)
            self.gui_window = g.add_slider("Plot window (s)", min=2.0, max=MAX_WINDOW_S, step=1.0,
                                           initial_value=self.window_s)
            self.gui_enable = {name: g.add_checkbox(CHART_LABELS[name], self.enabled[name]) for name in CHARTS}
        self._callbacks()
        if sources:
            self.set_sources(sources)

    # -- GUI ------------------------------------------------------------------------------
    def _callbacks(self) -> None:
        @self.gui_robot.on_update
        async def _(event) -> None:
            name = str(event.target.value)
            with self._lock:  # decided under the lock: set_sources may be half-way (selected None)
                if name in self._sources and name != self._selected:
                    self.select(name)
                elif name not in self._sources and self._selected is not None:
                    event.target.value = self._selected  # not one of the options

        @self.gui_window.on_update
        async def _(event) -> None:
            val = float(event.target.value)
            if math.isfinite(val):
                self.window_s = min(max(val, 2.0), MAX_WINDOW_S)

        for name, cb in self.gui_enable.items():
            self._enable_cb(name, cb)

    def _enable_cb(self, name: str, cb) -> None:
        @cb.on_update
        async def _(event) -> None:
            self.set_enabled(name, bool(event.target.value))

    def set_enabled(self, name: str, on: bool) -> None:
        """Show or hide one chart (a hidden chart is neither sampled into nor sent)."""
        if name not in self.enabled:
            raise KeyError(f"no chart {name!r}; charts: {CHARTS}")
        with self._lock:
            self.enabled[name] = bool(on)
            ch = self._charts.get(name)
            if ch is not None:
                ch.handle.visible = bool(on)
            self._pushed = None  # the next push sends the charts now shown
            cb = self.gui_enable[name]
            if cb.value != bool(on):
                cb.value = bool(on)

    def set_sources(self, sources: Mapping[str, PlotSource]) -> None:
        """Replace the robots that can be plotted (e.g. after loading a file); shows the first."""
        with self._lock:
            self._sources = dict(sources)
            names = list(self._sources) or ["–"]
            self.gui_robot.options = names
            self.gui_robot.visible = len(self._sources) > 1
            self._selected = None
            self.select(names[0] if self._sources else None)

    def select(self, name: str | None) -> None:
        """Plot the robot `name` (a key of the sources): rebuild the charts for its joints."""
        with self._lock:
            for ch in self._charts.values():
                try:
                    ch.handle.remove()
                except Exception:
                    pass
            self._charts = {}
            self._ring = None
            self._prev = None
            self._pushed = None
            self._const_buf = {}
            self._selected = name
            src = self._sources.get(name) if name is not None else None
            if src is None:
                return
            if self.gui_robot.value != name:
                self.gui_robot.value = name
            self._build(src)

    def _build(self, src: PlotSource) -> None:
        n = len(src.joint_names)
        measured = src.measured_q() is not None
        # ring columns: q (n), measured (n, NaN when absent), speed % (n), target, loop (mm),
        # sigma, sigma threshold, step us, rate Hz
        self._cols = {"q": slice(0, n), "meas": slice(n, 2 * n), "vel": slice(2 * n, 3 * n)}
        base = 3 * n
        self._cols.update(target=base, loop=base + 1, sigma=base + 2, sigma_warn=base + 3,
                          step=base + 4, rate=base + 5)
        cap = int(MAX_WINDOW_S * self.sample_hz) + 2
        self._ring = Ring(base + 6, cap)
        self._scale = np.array([_display_factor(k) for k in src.joint_kinds])
        self._speed = np.where(src.speed_limits > 0, src.speed_limits, np.inf)
        x_series = {"label": "t (s)"}
        with self.folder:
            # joints: value series, then measured, then the finite limit lines (dashed)
            series = [x_series]
            chans = list(range(n))
            for i, nm in enumerate(src.joint_names):
                unit = "mm" if src.joint_kinds[i] == "prismatic" else "deg"
                series.append({"label": f"{nm} ({unit})", "stroke": PALETTE[i % len(PALETTE)], "width": 1.5})
            if measured:
                for i, nm in enumerate(src.joint_names):
                    series.append({"label": f"{nm} measured", "stroke": PALETTE[i % len(PALETTE)],
                                   "width": 1.0, "dash": (2.0, 3.0)})
                chans += list(range(n, 2 * n))
            consts = []
            for i in range(n):
                for b in src.limits[i]:
                    if math.isfinite(b):
                        consts.append(float(b) * self._scale[i])
                        series.append({"label": f"{src.joint_names[i]} limit", "stroke": PALETTE[i % len(PALETTE)],
                                       "width": 1.0, "dash": (6.0, 4.0)})
            self._add("joints", series, chans, consts)
            series = [x_series] + [{"label": nm, "stroke": PALETTE[i % len(PALETTE)], "width": 1.5}
                                   for i, nm in enumerate(src.joint_names)]
            series += [{"label": "limit", "stroke": "#c03030", "dash": (6.0, 4.0), "width": 1.0}] * 2
            self._add("velocities", series, list(range(2 * n, 3 * n)), [100.0, -100.0])
            self._add("errors", [x_series, {"label": "target (mm)", "stroke": PALETTE[0], "width": 1.5},
                                 {"label": "loop (mm)", "stroke": PALETTE[1], "width": 1.5}],
                      [base, base + 1], [])
            self._add("sigma", [x_series, {"label": "σ_min", "stroke": PALETTE[2], "width": 1.5},
                                {"label": "warning", "stroke": "#e08a3a", "dash": (6.0, 4.0), "width": 1.0}],
                      [base + 2, base + 3], [])
            self._add("engine", [x_series, {"label": "step (µs)", "stroke": PALETTE[4], "width": 1.5, "scale": "us"},
                                 {"label": "rate (Hz)", "stroke": PALETTE[5], "width": 1.5, "scale": "hz"}],
                      [base + 4, base + 5], [],
                      axes=({}, {"scale": "us", "label": "µs"}, {"scale": "hz", "side": 1, "label": "Hz"}))

    def _add(self, name: str, series: list, channels: list[int], constants: list[float], axes=None) -> None:
        if len(series) < 2:  # nothing to draw (a robot without joints has no joint chart)
            return
        data = tuple(np.zeros(1) for _ in series)
        h = self.server.gui.add_uplot(data=data, series=tuple(series), title=CHART_TITLES[name], aspect=1.6,
                                      axes=axes, visible=self.enabled[name], legend={"live": False},
                                      scales={"x": {"time": False}})
        self._charts[name] = _Chart(name, h, channels, constants)

    # -- sampling and sending -----------------------------------------------------------------
    def sample(self, now: float | None = None) -> None:
        """Read the selected source once into the ring (the plot thread calls this)."""
        with self._lock:
            src = self._sources.get(self._selected) if self._selected is not None else None
            ring = self._ring
            if src is None or ring is None:
                return
            now = time.monotonic() if now is None else now
            cols = self._cols
            row = np.zeros(ring.y.shape[1])  # one small row per sample (not per push); 0 = unknown
            q = np.asarray(src.q, dtype=float)
            row[cols["q"]] = q * self._scale
            if self.enabled["joints"]:
                mq = src.measured_q()
                if mq is not None:
                    row[cols["meas"]] = np.asarray(mq, dtype=float) * self._scale
            if self._prev is not None and now > self._prev[0]:
                row[cols["vel"]] = 100.0 * (q - self._prev[1]) / (now - self._prev[0]) / self._speed
            self._prev = (now, q)
            if self.enabled["errors"]:
                res = src.last_result
                row[cols["target"]] = 1000.0 * _num(getattr(res, "target_error_m", None))
                row[cols["loop"]] = 1000.0 * _num(getattr(res, "loop_error_m", None))
            if self.enabled["sigma"]:
                smin, warn = src.sigma()
                row[cols["sigma"]], row[cols["sigma_warn"]] = _num(smin), _num(warn)
            if self.enabled["engine"]:
                st = src.stats
                row[cols["step"]] = _num(getattr(st, "solve_median_us", None))
                row[cols["rate"]] = _num(getattr(st, "rate_hz", None))
            ring.push(now - self._t0, row)

    def push(self, now: float | None = None, force: bool = False) -> int:
        """Send the enabled charts' windows to the browsers; returns how many were sent.

        Nothing is sent while every enabled series stays where it was at the last push (a robot
        at rest): the charts stop scrolling instead of redrawing the same lines 4 times a
        second in every browser; `force` sends anyway."""
        with self._lock:
            ring = self._ring
            if ring is None or ring.n == 0:
                return 0
            cols = [c for name, ch in self._charts.items() if self.enabled[name] for c in ch.channels]
            latest = ring.last()[cols]
            if not force and self._pushed is not None and self._pushed.shape == latest.shape \
                    and np.array_equal(self._pushed, latest):
                return 0
            self._pushed = latest.copy()
            now = (time.monotonic() if now is None else now) - self._t0
            t, y = ring.ordered(now - self.window_s)
            if t.size == 0:
                return 0
            x = t - now  # seconds before now (the x axis reads -window .. 0)
            sent = 0
            with self.server.atomic():
                for name, ch in self._charts.items():
                    if not self.enabled[name]:
                        continue
                    arrays = [x] + [y[c] for c in ch.channels]
                    if ch.constants:
                        buf = self._const_buf.get(name)
                        if buf is None or buf.shape[1] < t.size:
                            buf = np.repeat(np.asarray(ch.constants, dtype=float)[:, None], ring.capacity, axis=1)
                            self._const_buf[name] = buf
                        arrays += [buf[k, :t.size] for k in range(len(ch.constants))]
                    ch.handle.data = tuple(arrays)
                    sent += 1
            self.pushes += 1
            return sent

    def last_values(self, chart: str = "joints") -> np.ndarray | None:
        """The latest sample of a chart's channels, in display units (what its series end on)."""
        with self._lock:
            ch = self._charts.get(chart)
            if ch is None or self._ring is None:
                return None
            last = self._ring.last()
            return None if last is None else last[ch.channels].copy()

    # -- thread -----------------------------------------------------------------------------
    def start(self) -> None:
        """Start the plot thread (idempotent)."""
        if self._thread is not None and self._thread.is_alive():
            return
        self._stop.clear()
        self._thread = threading.Thread(target=self._loop, name="cinegen-plots", daemon=True)
        self._thread.start()

    def _loop(self) -> None:
        period = 1.0 / self.sample_hz
        last_push = 0.0
        while not self._stop.wait(period):
            try:
                if not any(self.enabled.values()):
                    continue
                now = time.monotonic()
                self.sample(now)
                if now - last_push >= 1.0 / self.push_hz - 0.5 * period:
                    last_push = now
                    self.push(now)
            except Exception:  # the charts must never stop the app
                log.exception("plots")

    def close(self) -> None:
        """Stop the thread (idempotent; the GUI handles stay until the server stops)."""
        self._stop.set()
        t = self._thread
        if t is not None and t is not threading.current_thread():
            t.join(timeout=2.0)
        self._thread = None


def diagnostics_folder(server: viser.ViserServer,
                       handles: Sequence[viser.GuiMarkdownHandle] = ()) -> viser.GuiFolderHandle:
    """The collapsed "Diagnostics" folder for the numbers that stay as text (solver status,
    engine timing, rejected poses, singularity values). Returns the folder; `handles` (GUI
    elements made elsewhere) are re-created inside it: viser cannot move an element, so each
    markdown is copied (same content, visibility) and the old one removed; callers then use
    `folder.moved[old] -> new`."""
    g = server.gui
    folder = g.add_folder("Diagnostics", expand_by_default=False)
    folder.moved = {}
    with folder:
        for h in handles:
            content = getattr(h, "content", None)
            if content is None:
                continue
            new = g.add_markdown(content, visible=getattr(h, "visible", True))
            folder.moved[h] = new
            try:
                h.remove()
            except Exception:
                pass
    return folder


def _num(x) -> float:
    try:
        v = float(x)
    except (TypeError, ValueError):
        return 0.0
    return v if math.isfinite(v) else 0.0  # uPlot auto-ranges over numbers only
