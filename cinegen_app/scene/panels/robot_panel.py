"""The Robot panel ("Robot link" folder): per linked robot its link status, Enable motion, Stop and a deadman.

Shown only with `cinegen serve --driver ...`. Per robot that has a robot link:

    status bar   green: link ok · yellow: waiting for the first measured state · red: lost
    text         driver, link, command rate, measured age, latency (the round trip from the
                 robot's ack: "latency N ms · p95 M ms", or "latency unknown"), tracking error now / worst (joint),
                 gap commanded-measured (link), bad messages and the last one, other commanders
    Enable motion  checkbox, off at start; `link.enable(value)`, set back off when refused and
                 switched off by the link's disabled / stopped / link lost events
    Stop         button: decelerate to standstill within the limits, latched (any client may stop)
    Show prediction  checkbox, off at start: the predicted robot (prediction_view.py)
    events       the last few link events
    Colour by    (below the rows) each link coloured by a value the robot reports (colour_by.py)

Deadman: `cinegen serve ... --deadman-button KEY` makes key KEY of the robot's serial 6-dof
device a deadman: motion is enabled while it is held and disabled when it is released (a
`cinegen-deadman` thread polls the held keys at 50 Hz).
"""

from __future__ import annotations

import logging
import threading
import time
from typing import TYPE_CHECKING, Any

import numpy as np

from .base import Panel, _remove_all

if TYPE_CHECKING:
    from ..drawing.prediction_view import Prediction
    from ..live import LiveRobot
    from .host import PanelHost
    from ..charts.latency_plot import LatencyChart, TelemetryChart

log = logging.getLogger(__name__)

#: Link status -> bar colour.
LINK_COLORS = {"ok": "green", "waiting": "yellow", "lost": "red"}
#: Link events shown in the panel.
EVENTS_SHOWN = 5
#: Deadman polls a second.
DEADMAN_HZ = 50.0
#: The measured telemetry drawn in the Plots folder when a robot sends it: (state field, unit).
TELEMETRY_CHARTS = (("temperature", "°C"), ("effort", "N·m or N"))


def _joint_value(limits, joint: str, value: float) -> str:
    """A joint difference in the GUI units of `joint` (deg or mm)."""
    try:
        i = limits.names.index(joint)
    except ValueError:
        return f"{value:.4g}"
    return f"{np.degrees(value):.2f} deg" if limits.revolute[i] else f"{value * 1000:.1f} mm"


def status_markdown(st, limits, ghost=None) -> str:
    """The text of one robot's link status (`st` a RobotStatus)."""
    link = {"ok": "ok", "waiting": "waiting for the robot", "lost": "**LOST** 🔴"}.get(st.link, st.link)
    age = "–" if st.measured_age is None else f"{st.measured_age * 1000:.0f} ms"
    motion = "enabled" if st.enabled else ("stopped (latched)" if st.stopped else "off")
    lines = [f"driver **{st.driver}** · link {link} · motion {motion}",
             f"command rate {st.command_rate:.1f} Hz · measured age {age} · commands {st.commands_sent}",
             latency_text(getattr(st, "latency", None))]
    if st.worst_joint:
        lines.append(f"tracking error {_joint_value(limits, st.worst_joint, st.tracking_error)} "
                     f"({st.worst_joint}) · worst {_joint_value(limits, st.worst_joint, st.worst_tracking_error)}")
    if ghost is not None and ghost.gap_node is not None:
        warn = " ⚠" if ghost.lagging else ""
        model = getattr(getattr(ghost, "robot", None), "robot", None)  # the LiveRobot's Robot
        node = (model.name_of(ghost.gap_node) if model is not None else None) or ghost.gap_node
        lines.append(f"gap commanded–measured {ghost.gap * 1000:.1f} mm (link {node}){warn}")
    if st.limit_joints:
        lines.append(f"target clipped at the limits of {', '.join(st.limit_joints)}")
    bad = f"bad messages {st.bad_messages}"
    if st.bad_messages:
        bad += f" (last: {st.last_bad})"
    others = st.driver_info.get("other_commanders")
    if others:
        bad += f" · **{others} other app(s) command this robot**"
    lines.append(bad)
    return "\n\n".join(lines)


def latency_text(lat: dict | None) -> str:
    """"latency N ms · p95 M ms" (the median and 95th percentile round trip), or "latency unknown"."""
    if not lat:
        return "latency unknown"
    return f"latency {lat['median'] * 1000:.0f} ms · p95 {lat['p95'] * 1000:.0f} ms"


def events_markdown(events) -> str:
    rows = [f"{time.strftime('%H:%M:%S', time.localtime(e.time))} {e.kind}" + (f": {e.detail}" if e.detail else "")
            for e in events]
    return "\n\n".join(rows) or "no events yet"


class RobotRow:
    """The GUI elements of one linked robot."""

    def __init__(self, panel: "RobotPanel", r: "LiveRobot"):
        g = panel.gui
        self.panel_app = panel.app
        self.robot = r
        self.link = r.teleop.link
        p = r.prefix
        self.bar = g.add_progress_bar(100.0, color=LINK_COLORS["waiting"])
        self.md = g.add_markdown("")
        self.enable = g.add_checkbox(f"{p}Enable motion", False,
                                     hint="stream the commanded robot to the robot (within its limits)")
        with panel.app.panels.tabs.above() as order:  # visible from every tab (tabs.py)
            self.stop = g.add_button(f"{p}Stop", color="red", hint="decelerate to standstill and stay stopped",
                                     order=order)
        self.show_prediction = g.add_checkbox(f"{p}Show prediction", False,
                                              hint="where the robot will be once the commands sent have arrived")
        self.prediction: Prediction | None = None  # made when first shown
        self.events_md = g.add_markdown("")
        self.handles = [self.bar, self.md, self.enable, self.stop, self.show_prediction, self.events_md]
        self._callbacks(panel)
        r.teleop.on_motion_off = self.motion_off

    def _callbacks(self, panel: "RobotPanel") -> None:
        app, link = panel.app, self.link

        @self.enable.on_update
        async def _(event) -> None:
            if event.client_id is None:
                return  # our own update
            value = bool(event.target.value)
            if value and not app.allow(event.client_id, "robot"):
                self.enable.value = False
                return
            ok = link.enable(value)
            if not ok or link.enabled != value:  # refused, or switched off meanwhile
                self.enable.value = link.enabled
            panel.refresh_row(self)

        @self.stop.on_click
        async def _(event) -> None:
            link.stop()  # anyone may stop a robot
            self.enable.value = False
            panel.refresh_row(self)

        @self.show_prediction.on_update
        async def _(event) -> None:
            self.predict(bool(event.target.value))

    def predict(self, on: bool) -> None:
        """Show or hide the predicted robot (built the first time)."""
        if on and self.prediction is None:
            from ..drawing.prediction_view import Prediction
            with self.panel_app.build_lock, self.robot.server.atomic():
                self.prediction = Prediction(self.panel_app, self.robot, self.link)
                self.prediction.build()
        if self.prediction is not None:
            self.prediction.show(on)

    def motion_off(self, kind: str) -> None:
        """Link thread: the link disabled motion (disabled, stopped, link lost)."""
        if not self.link.enabled:
            self.enable.value = False

    def remove(self) -> None:
        _remove_all(self.handles)
        if self.prediction is not None:
            self.prediction.close()
            self.prediction.view.remove()
            self.prediction = None


class RobotPanel(Panel):
    """"Robot link": one row per robot with a robot link (see the module docstring)."""

    def __init__(self, app: PanelHost, deadman_button=None):
        super().__init__(app)
        self.rows: list[RobotRow] = []
        self.deadman_button = deadman_button
        self._deadman_held: dict[str, bool] = {}
        self._deadman_thread: threading.Thread | None = None
        self.latency_chart: LatencyChart | None = None  # in the Plots folder, made on the first refresh
        self.telemetry_charts: dict[tuple[str, str], TelemetryChart] = {}  # (robot, kind): made when first sent

    def build(self) -> None:
        # right after the top controls ("free"), above Display: visible without scrolling
        try:
            order = float(self.app.panels.controls.free.order) + 0.5
        except (AttributeError, TypeError, ValueError):
            order = None
        self.folder = self.gui.add_folder("Robot link", order=order)
        from ..drawing.colour_by import ColourBy
        with self.folder:  # below the rows (they are rebuilt, this stays)
            self.colour_by = ColourBy(self.app, order=1e6)

    def rebuild(self) -> None:
        for row in self.rows:
            row.remove()
        self.rows = []
        with self.folder:
            for r in self.app.robots:
                if getattr(r, "teleop", None) is not None:
                    self.rows.append(RobotRow(self, r))
        for row in self.rows:
            row.enable.value = row.link.enabled
            self.refresh_row(row)
        self.colour_by.set_robots([(row.robot, row.link) for row in self.rows])
        if self.latency_chart is not None:
            self.latency_chart.remove()
            self.latency_chart = None
        for chart in self.telemetry_charts.values():
            chart.remove()
        self.telemetry_charts = {}
        if self.deadman_button is not None and self._deadman_thread is None:
            self._deadman_thread = threading.Thread(target=self._deadman, name="cinegen-deadman", daemon=True)
            self._deadman_thread.start()

    def refresh(self, now: float) -> None:
        for row in list(self.rows):
            self.refresh_row(row)
        try:
            self.colour_by.update()
            self._latency(now)
        except Exception:
            log.exception("colour by / latency chart")

    def _latency(self, now: float) -> None:
        plots = getattr(self.app, "plots", None)
        folder = getattr(plots, "folder", None)
        if not self.rows or folder is None:
            return
        if self.latency_chart is None:
            from ..charts.latency_plot import LatencyChart
            self.latency_chart = LatencyChart(self.app.server, folder, [row.robot.name for row in self.rows])
        self.latency_chart.sample(now, {row.robot.name: row.link.status().latency for row in self.rows})
        for row in list(self.rows):  # the telemetry the robot reports: a chart each, once sent
            state = row.link.driver.measured()
            for kind, unit in TELEMETRY_CHARTS:
                values = getattr(state, kind, None) if state is not None else None
                key = (row.robot.name, kind)
                chart = self.telemetry_charts.get(key)
                if chart is None and values is not None:
                    from ..charts.latency_plot import TelemetryChart
                    chart = self.telemetry_charts[key] = TelemetryChart(self.app.server, folder, row.robot.name, kind,
                                                                        unit, list(row.link.limits.names))
                if chart is not None:
                    chart.sample(now, values)

    def refresh_row(self, row: RobotRow) -> None:
        st = row.link.status()
        row.bar.color = LINK_COLORS.get(st.link, "gray")
        row.md.content = status_markdown(st, row.link.limits, getattr(row.robot, "ghost", None))
        row.events_md.content = events_markdown(list(row.link.events)[-EVENTS_SHOWN:])

    # -- deadman ----------------------------------------------------------------------------
    def _deadman(self) -> None:
        key = self.deadman_button
        stop = self.app.stop_event
        while not stop.wait(1.0 / DEADMAN_HZ):
            for row in list(self.rows):
                try:
                    self._deadman_row(row, key)
                except Exception:
                    log.exception("deadman")

    def _deadman_row(self, row: RobotRow, key: Any) -> None:
        held = any(key in _held_keys(s) for s in list(row.robot.sensors.values()))
        was = self._deadman_held.get(row.robot.name, False)
        if held == was:
            return
        self._deadman_held[row.robot.name] = held
        if held:
            row.enable.value = bool(row.link.enable(True))
        else:
            row.link.disable("deadman released")
            row.enable.value = False


def _held_keys(sensor) -> frozenset:
    """The keys held down on a serial 6-dof device (its mapping keeps the last pressed set)."""
    mapping = getattr(sensor, "mapping", None)
    return frozenset(getattr(mapping, "_pressed", frozenset()) or ())
