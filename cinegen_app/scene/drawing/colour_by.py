"""Colour by: each link of a linked robot drawn in the colour of a per-joint value its robot reports.

In the "Robot link" folder (with `cinegen serve --driver ...`):

    Colour by   none, and as available: temperature (°C), effort (|N·m| or |N|), tracking error
                (|commanded - measured|, deg or mm), limit margin (distance of the measured joint
                to its nearer limit, deg or mm), speed (|measured velocity| as % of the joint's
                velocity limit), clearance (for a robot with collision shapes or obstacles: each
                link's distance to the nearest obstacle or other link, mm) and each named field
                the robot sends (its own unit)
    warn, alarm thresholds of the chosen value (0: off); a link beyond them is drawn amber / red
                (for the limit margin and the clearance: below them)
    legend      the colour map with its range and unit, and the thresholds

Each joint's value colours the link that joint moves (the commanded robot's graphics files,
URDF meshes and generated geometry: body and joint cylinder; `RobotView.tint`). The map is viridis (perceptually
uniform; matplotlib's, sampled at 9 stops and interpolated): dark violet at the good end of the
range, yellow at the bad end (for the limit margin the small values are the bad end). Fixed
ranges: temperature 20-80 °C, tracking error 0-5, limit margin 0-45, speed 0-100 %, clearance
0-200 mm (of the commanded robot: the links drawn); effort and
named fields range from 0 (or their smallest value) to the largest value seen since chosen.

Cost: the values are read in the GUI thread (`update`, at the GUI refresh rate) from the link's
status and latest measured state; a link's colour is queued only when it changed by a visible
step (1/48 of the map, or its threshold state), and sent by the publisher thread (`publish`, a
publisher source) with the pose batches. The engine does nothing for it.
"""

from __future__ import annotations

import logging
import threading
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from ...robot.link import RobotLink
    from .host import DrawingHost, DrawnRobot

log = logging.getLogger(__name__)

NONE = "none"
#: matplotlib's viridis at 9 equally spaced stops (the published data, `viridis(np.linspace(0, 1, 9))`):
#: a table instead of a dependency (matplotlib is not installed); linear interpolation between stops
VIRIDIS = np.array([(0x44, 0x01, 0x54), (0x47, 0x2D, 0x7B), (0x3B, 0x52, 0x8B), (0x2C, 0x72, 0x8E),
                    (0x21, 0x91, 0x8C), (0x28, 0xAE, 0x80), (0x5E, 0xC9, 0x62), (0xAD, 0xDC, 0x30),
                    (0xFD, 0xE7, 0x25)], dtype=float)
WARN_COLOR = (255, 176, 0)  # amber
ALARM_COLOR = (220, 30, 30)  # red
#: colour levels of the map: a link is re-coloured when its value moved by one of these
LEVELS = 48


def colour_at(x: float) -> tuple[int, int, int]:
    """The viridis colour at x in [0, 1] (clipped)."""
    x = min(max(float(x), 0.0), 1.0) if np.isfinite(x) else 0.0
    f = x * (len(VIRIDIS) - 1)
    i = min(int(f), len(VIRIDIS) - 2)
    c = VIRIDIS[i] + (f - i) * (VIRIDIS[i + 1] - VIRIDIS[i])
    return tuple(int(round(v)) for v in c)


@dataclass
class Spec:
    """How one quantity is shown: unit, range (None: from the values), thresholds, which end is bad."""

    unit: str
    lo: float | None
    hi: float | None
    warn: float = 0.0
    alarm: float = 0.0
    low_is_bad: bool = False


SPECS = {
    "temperature": Spec("°C", 20.0, 80.0, 60.0, 75.0),
    "effort": Spec("N·m or N", 0.0, None),
    "tracking error": Spec("deg or mm", 0.0, 5.0, 2.0, 4.0),
    "limit margin": Spec("deg or mm", 0.0, 45.0, 10.0, 3.0, low_is_bad=True),
    "speed": Spec("% of vmax", 0.0, 100.0, 80.0, 95.0),
    "clearance": Spec("mm", 0.0, 200.0, 50.0, 20.0, low_is_bad=True),
}
#: per link, not per joint: the distance of its collision shapes to the nearest obstacle or other link
CLEARANCE = "clearance"
DERIVED = ("tracking error", "limit margin", "speed")


def available(states, clearance: bool = False) -> list[str]:
    """The dropdown's options for the latest measured states of the linked robots (clearance:
    a robot has collision pairs)."""
    out = [NONE]
    fields: list[str] = []
    any_state = False
    for st in states:
        if st is None:
            continue
        any_state = True
        for k in ("temperature", "effort"):
            if getattr(st, k, None) is not None and k not in out:
                out.append(k)
        fields += [k for k in getattr(st, "fields", {}) if k not in fields]
    if any_state:
        out += list(DERIVED)
    if clearance:
        out.append(CLEARANCE)
    return out + [f for f in fields if f not in out]


def link_clearance(kin, model, q) -> dict[int, float]:
    """{node: the smallest distance (m) of its collision shapes to an obstacle or another link's
    shapes} over the model's checked pairs at q (numpy: `collision.rows.distances_reference`)."""
    from ...collision.rows import distances_reference
    arrays = model.arrays
    if arrays.n_pairs == 0:
        return {}
    dist, _ = distances_reference(kin, q, arrays)
    out: dict[int, float] = {}
    P = arrays.n_pairs
    pa, pb, ptype = (np.asarray(x)[:P] for x in (arrays.pa, arrays.pb, arrays.ptype))
    for k in range(P):
        ends = [pa[k]] + ([pb[k]] if ptype[k] == 0 else [])
        for shape in ends:
            node = kin.nodes[int(arrays.snode[shape])]
            out[node] = min(out.get(node, np.inf), float(dist[k]))
    return out


def joint_values(kind: str, state, status, limits) -> np.ndarray | None:
    """Per joint value of `kind` in display units (°C, N·m, deg or mm, %), or None."""
    if state is None:
        return None
    gui = np.where(limits.revolute, 180.0 / np.pi, 1000.0)
    if kind == "temperature":
        return None if state.temperature is None else np.asarray(state.temperature, dtype=float)
    if kind == "effort":
        return None if state.effort is None else np.abs(np.asarray(state.effort, dtype=float))
    if kind == "tracking error":
        if status is None or status.commanded is None or status.measured is None:
            return None
        return np.abs(status.commanded - status.measured) * gui
    if kind == "limit margin":
        q = np.asarray(state.position, dtype=float)
        return np.minimum(q - limits.lower, limits.upper - q) * gui
    if kind == "speed":
        return 100.0 * np.abs(np.asarray(state.velocity, dtype=float)) / limits.vmax
    v = state.fields.get(kind)
    return None if v is None else np.asarray(v, dtype=float)


def unit_of(kind: str, states) -> str:
    if kind in SPECS:
        return SPECS[kind].unit
    for st in states:
        if st is not None and kind in st.units:
            return st.units[kind]
    return ""


class Painter:
    """The colours of one linked live robot's links."""

    def __init__(self, robot: DrawnRobot, link: RobotLink):
        self.robot = robot
        self.link = link
        kin = robot.kin
        cols = np.arange(link.limits.n) if link.limits.index is None else np.asarray(link.limits.index)
        by_col = {kin.joint_index[j]: j for j in kin.joints}
        self.nodes = [by_col.get(int(c)) for c in cols]  # the link each joint moves
        self.shown: dict[int, Any] = {}  # node -> the level / threshold key last queued
        self.coloured: set[int] = set()  # nodes drawn in a colour of the map (not their own)
        self.pending: dict[int, tuple[int, int, int] | None] = {}
        self._joint_own: dict[int, tuple] = {}  # the joint cylinders' own colours
        self.lock = threading.Lock()

    def state(self):
        return self.link.driver.measured()

    def collision_model(self):
        """The robot's collision model when it has checked pairs (shapes or obstacles), else None."""
        from ...collision.avoid import wants_avoidance
        from ...collision.limit import collision_limit
        try:
            limit = collision_limit(self.robot.engine.solver)
            if not limit.built and not wants_avoidance(self.robot.kin):
                return None
            model = limit.model
            return model if model.arrays.n_pairs else None
        except Exception:
            log.debug("collision model of %s", self.robot.name, exc_info=True)
            return None

    def clearance(self) -> np.ndarray | None:
        """Per joint (the link it moves) the link's clearance, mm; NaN for links without shapes."""
        model = self.collision_model()
        if model is None:
            return None
        by_node = link_clearance(self.robot.kin, model, np.asarray(self.robot.engine.q, dtype=float))
        return np.array([by_node.get(nid, np.nan) * 1000.0 if nid is not None else np.nan for nid in self.nodes])

    def paint(self, values: np.ndarray | None, lo: float, hi: float, spec_low_bad: bool,
              warn: float, alarm: float) -> int:
        """Queue the links whose colour changed by a visible step; values None: uncolour all."""
        queued = 0
        for j, nid in enumerate(self.nodes):
            if nid is None:
                continue
            if values is None or j >= len(values) or not np.isfinite(values[j]):
                key, colour = None, None
            else:
                v = float(values[j])
                bad = (lambda t: t > 0 and v <= t) if spec_low_bad else (lambda t: t > 0 and v >= t)
                x = (v - lo) / (hi - lo) if hi > lo else 0.0
                x = 1.0 - x if spec_low_bad else x
                if bad(alarm):
                    key, colour = "alarm", ALARM_COLOR
                elif bad(warn):
                    key, colour = "warn", WARN_COLOR
                else:
                    level = int(round(min(max(x, 0.0), 1.0) * (LEVELS - 1)))
                    key, colour = level, colour_at(level / (LEVELS - 1))
            if nid in self.shown and self.shown[nid] == key:
                continue
            self.shown[nid] = key
            if key is None and nid not in self.coloured:
                continue  # never coloured: nothing to undo
            if key is None:
                self.coloured.discard(nid)
            else:
                self.coloured.add(nid)
            with self.lock:
                self.pending[nid] = colour
            queued += 1
        return queued

    def publish(self) -> int:
        """Publisher thread: send the queued colours; returns how many links were set."""
        with self.lock:
            pending, self.pending = self.pending, {}
        view = self.robot.view
        for nid, colour in pending.items():
            try:
                view.tint(nid, colour)  # the body and the graphics files
                for h in view.geom_nodes.get(nid, []):  # and the joint's own cylinder
                    if str(getattr(h, "name", "")).endswith("/geom/joint"):
                        own = self._joint_own.setdefault(nid, tuple(h.color))
                        h.color = own if colour is None else colour
            except Exception:
                log.debug("colour link %s", nid, exc_info=True)
        return len(pending)


class ColourBy:
    """The Colour by dropdown, warn / alarm inputs and legend; `update` from the GUI thread."""

    def __init__(self, app: DrawingHost, order: float | None = None):
        self.app = app
        g = app.server.gui
        kw = {} if order is None else {"order": order}
        self.kind = NONE
        self.options = [NONE]
        self.dropdown = g.add_dropdown("Colour by", self.options, initial_value=NONE,
                                       hint="colour each link by a value its robot reports", **kw)
        self.warn = g.add_number("warn", 0.0, step=0.1, hint="drawn amber beyond this (0: off)", **kw)
        self.alarm = g.add_number("alarm", 0.0, step=0.1, hint="drawn red beyond this (0: off)", **kw)
        self.legend = g.add_html("", **kw)
        self.warn.visible = self.alarm.visible = self.legend.visible = False
        self.painters: list[Painter] = []
        self.thresholds: dict[str, tuple[float, float]] = {}
        self.seen: tuple[float, float] | None = None  # the range of values seen (auto ranges)
        self._legend = ""
        self._lock = threading.Lock()
        self._registered = False  # as a publisher source (the app makes its publisher after the panels)

        @self.dropdown.on_update
        async def _(event) -> None:
            self.choose(str(event.target.value))

        for h in (self.warn, self.alarm):
            @h.on_update
            async def _(event) -> None:
                if self.kind != NONE:
                    self.thresholds[self.kind] = (float(self.warn.value), float(self.alarm.value))
                self.repaint()

    def set_robots(self, pairs: list[tuple[DrawnRobot, RobotLink]]) -> None:
        """The linked robots [(LiveRobot, RobotLink)] (after every rebuild)."""
        with self._lock:
            self.painters = [Painter(r, link) for r, link in pairs]

    def choose(self, kind: str) -> None:
        self.kind = kind
        self.seen = None
        if kind != NONE and kind not in self.thresholds:
            spec = SPECS.get(kind)
            self.thresholds[kind] = (spec.warn, spec.alarm) if spec else (0.0, 0.0)
        show = kind != NONE
        self.warn.visible = self.alarm.visible = self.legend.visible = show
        if show:
            w, a = self.thresholds[kind]
            self.warn.value, self.alarm.value = w, a
        self.repaint()

    def repaint(self) -> None:
        for p in self.painters:
            p.shown.clear()  # every link again (a threshold or the quantity changed)
        self.update()

    def update(self) -> None:
        """GUI thread: refresh the options, compute the colours, queue the changed ones."""
        with self._lock:
            painters = list(self.painters)
        states = [p.state() for p in painters]
        opts = available(states, clearance=any(p.collision_model() is not None for p in painters))
        if self.kind not in opts and self.kind != NONE:
            opts.append(self.kind)  # keep the choice while its value is absent for a moment
        if opts != self.options:
            self.options = opts
            self.dropdown.options = opts
        kind = self.kind
        spec = SPECS.get(kind, Spec(unit_of(kind, states), None, None))
        vals = []
        for p, st in zip(painters, states):
            if kind == CLEARANCE:
                v = p.clearance()
            else:
                v = None if kind == NONE else joint_values(kind, st, p.link.status() if kind == "tracking error" else None,
                                                           p.link.limits)
            vals.append(v)
        lo, hi = self._range(spec, [v for v in vals if v is not None])
        warn, alarm = self.thresholds.get(kind, (0.0, 0.0))
        queued = sum(p.paint(v, lo, hi, spec.low_is_bad, warn, alarm) for p, v in zip(painters, vals))
        if kind != NONE:
            self._show_legend(kind, spec.unit if kind in SPECS else unit_of(kind, states), lo, hi, warn, alarm,
                              spec.low_is_bad)
        if queued:
            pub = getattr(self.app, "publisher", None)
            if not self._registered and pub is not None:
                pub.add_source(self.publish)
                self._registered = True
            self.app.changed.set()

    def _range(self, spec: Spec, vals: list[np.ndarray]) -> tuple[float, float]:
        finite = [x for v in vals for x in np.asarray(v, dtype=float) if np.isfinite(x)]
        if finite:
            lo_v, hi_v = min(finite), max(finite)
            self.seen = (lo_v, hi_v) if self.seen is None else (min(self.seen[0], lo_v), max(self.seen[1], hi_v))
        seen = self.seen or (0.0, 1.0)
        lo = spec.lo if spec.lo is not None else min(0.0, seen[0])
        hi = spec.hi if spec.hi is not None else max(seen[1], lo + 1e-9)
        return float(lo), float(hi)

    def _show_legend(self, kind, unit, lo, hi, warn, alarm, low_bad) -> None:
        stops = ", ".join(f"rgb{colour_at(i / 8)}" for i in range(9))
        left, right = (hi, lo) if low_bad else (lo, hi)
        th = []
        if warn > 0:
            th.append(f'<span style="color:rgb{WARN_COLOR}">■ warn {"≤" if low_bad else "≥"} {warn:g}</span>')
        if alarm > 0:
            th.append(f'<span style="color:rgb{ALARM_COLOR}">■ alarm {"≤" if low_bad else "≥"} {alarm:g}</span>')
        html = (f'<div style="font-size:0.8em;padding:0 0.5em">{kind} [{unit}]'
                f'<div style="height:0.8em;border-radius:3px;background:linear-gradient(to right, {stops})"></div>'
                f'<div style="display:flex;justify-content:space-between"><span>{left:.3g}</span>'
                f'<span>{right:.3g}</span></div>{" · ".join(th)}</div>')
        if html != self._legend:
            self._legend = html
            self.legend.content = html

    def publish(self) -> int:
        """Publisher source: the queued link colours."""
        with self._lock:
            painters = list(self.painters)
        return sum(p.publish() for p in painters)
