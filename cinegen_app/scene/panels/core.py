"""The GUI panels, one class each, and the thread that refreshes their texts.

A panel is a `Panel` (base.py): `build()` once at start (in GUI order), `rebuild()` after the
shown robots changed, `refresh(now)` every 1/`rate_hz` s in the GUI thread; it sees the app as
a `PanelHost` (host.py). `Panels.add(panel)` appends a new one (a Robot panel, a recording
panel, plots). Every client action is first checked with `app.allow(client_id, action)`
(`App.allow`, where a permission check such as operator roles goes).

    Robot (dropdown) · error text · "Reset to home" · "free"
    Display       Show frames / Show meshes / Show generated geometry
    Singularity   bar + sigma_min and manipulability of the dragged task
    Diagnostics   (collapsed) solver and engine lines, rejected client poses
    Joints        per robot its joint table and one slider per joint (by joint name, else id)
    Constraints   per constraint its sensor dropdown and a remove button (a clicked gizmo:
                  also its "full pose <id>" checkbox, goals.py)
    Devices       per serial sensor its status, motion frame and gains (shown when there is one)
    Collision     avoidance, margin, influence distance, obstacles (obstacle_panel.py, added by the app)

The Singularity folder also holds the "Near a singularity" dropdown and the look-ahead text of
singularity_view.py (`LiveRobot.singularity_ahead`; its warning turns the bar amber).
"""

from __future__ import annotations

import logging
import math
import threading
import time
from typing import TYPE_CHECKING

import viser

from .. import goals
from . import formatting
from .base import DEVICE_RATE_HZ, GUI_RATE_HZ, Panel, _remove_all
from .device_panel import DevicesPanel
from ..charts.plots import diagnostics_folder
from .tabs import Tabs, tab_of

if TYPE_CHECKING:
    from ..constraints import Constraint
    from ..live import LiveRobot
    from .host import PanelHost

__all__ = ["GUI_RATE_HZ", "DEVICE_RATE_HZ", "Panel", "ControlsPanel", "DisplayPanel", "SingularityPanel",
           "StatusPanel", "JointsPanel", "ConstraintsPanel", "Panels"]

log = logging.getLogger(__name__)


def _attr(obj, name: str) -> float | None:
    """A float attribute of a solver result (None when absent or not a number)."""
    try:
        return float(getattr(obj, name))
    except (AttributeError, TypeError, ValueError):
        return None


class ControlsPanel(Panel):
    """The robot dropdown, the error text, "Reset to home" and "free"."""

    def build(self) -> None:
        app, g = self.app, self.gui
        self.picker = g.add_dropdown("Robot", [s.label for s in app.sources], initial_value=app.sources[0].label)

        @self.picker.on_update
        async def _(event) -> None:
            if event.client_id is None:
                return
            src = next((s for s in app.sources if s.label == event.target.value), None)
            if src is None or not app.allow(event.client_id, "select"):
                if app.current is not None:  # not one of the options: show the robot that is shown
                    event.target.value = app.current.label
            elif src is not app.current:
                threading.Thread(target=app.select, args=(src,), daemon=True).start()

        self.error = g.add_markdown("", visible=False)
        self.reset = g.add_button("Reset to home")

        @self.reset.on_click
        async def _(event) -> None:
            if not app.allow(event.client_id, "reset"):
                return
            app.history.checkpoint("reset")
            for r in list(app.robots):
                r.engine.reset()
            app.changed.set()

        self.free = g.add_button("free", hint="release every locked joint")

        @self.free.on_click
        async def _(event) -> None:
            if not app.allow(event.client_id, "free"):
                return
            for r in list(app.robots):
                r.engine.release_lock(None)
                r.engine.set_passive(None, False)
            app.changed.set()

    def show_error(self, text: str | None, title: str = "Error") -> None:
        if text:
            self.error.content = f"**{title}**\n\n```\n{text}\n```"
            self.error.visible = True
        else:
            self.error.visible = False
            self.error.content = ""

    def show_current(self) -> None:
        """The dropdown shows the robot that is shown."""
        cur = self.app.current
        if cur is not None and self.picker.value != cur.label:
            self.picker.value = cur.label


class DisplayPanel(Panel):
    """"Display": which parts of the robots are drawn."""

    def build(self) -> None:
        app, g = self.app, self.gui
        with g.add_folder("Display"):
            boxes = {"show_frames": g.add_checkbox("Show frames", app.show_frames),
                     "show_meshes": g.add_checkbox("Show meshes", app.show_meshes),
                     "show_geom": g.add_checkbox("Show generated geometry", app.show_geom)}
        for attr, box in boxes.items():
            self._on_box(attr, box)

    def _on_box(self, attr: str, box: viser.GuiCheckboxHandle) -> None:
        @box.on_update
        async def _(event) -> None:
            setattr(self.app, attr, bool(event.target.value))
            self.app.apply_visibility()


class SingularityPanel(Panel):
    """"Singularity": the bar (worst robot) and each robot's sigma_min and manipulability."""

    def build(self) -> None:
        self.folder = self.gui.add_folder("Singularity")  # singularity_view adds its mode dropdown
        with self.folder:
            self.bar = self.gui.add_progress_bar(0.0, color="green")
            self.md = self.gui.add_markdown("")

    def refresh(self, now: float) -> None:
        texts = []
        bar_val, bar_col = 0.0, "gray"
        for r in list(self.app.robots):
            smin, manip, node = r.singularity()
            if smin is not None:
                val, col = formatting.singularity_level(smin, r.sing.sigma_now)
                ahead = getattr(r, "singularity_ahead", None)  # scene/panels/singularity_view.py
                if ahead is not None and ahead.warn and col == "green":
                    col = "orange"  # amber ahead of time: predicted within its warning time
                if not texts or val < bar_val:
                    bar_val, bar_col = val, col
                texts.append(f"{r.prefix}node {node}: σ_min {smin:.4g} · manipulability {manip:.4g}")
                if ahead is not None and ahead.text:
                    texts.append(f"{r.prefix}{ahead.text}")
        self.bar.value = float(max(0.0, min(100.0, bar_val)))
        self.bar.color = bar_col
        self.md.content = "\n\n".join(texts) or "drag a link to see its task"


class StatusPanel(Panel):
    """"Diagnostics" (collapsed): the solver and engine lines of every robot, its sensors, the rejected client poses."""

    def build(self) -> None:
        with diagnostics_folder(self.app.server):  # collapsed: text a user opens when needed
            self.status_md = self.gui.add_markdown("")
            self.stats_md = self.gui.add_markdown("")

    def refresh(self, now: float) -> None:
        lines = []
        for r in list(self.app.robots):
            st = r.engine.stats
            res = r.engine.last_result
            lines.append(
                f"{r.prefix}solver **{st.status or '–'}**"
                f" · loop error {formatting.fmt_mm(_attr(res, 'loop_error_m'))}"
                f" / {formatting.fmt_deg(_attr(res, 'loop_error_rad'))}"
                f" · target error {formatting.fmt_mm(_attr(res, 'target_error_m'))}"
                f" / {formatting.fmt_deg(_attr(res, 'target_error_rad'))}"
                f" · iterations {getattr(res, 'iterations', '–')}\n\n{r.prefix}{formatting.stats_markdown(st)}")
            for sid, sen in sorted(r.sensors.items()):
                lines.append(f"{r.prefix}sensor {sid} ({getattr(sen, 'device', '?')} on "
                             f"{getattr(sen, 'port', '?')}): {getattr(sen, 'status', '?')}")
        self.status_md.content = "\n\n".join(lines)
        self.stats_md.content = f"rejected client poses: {self.app.rejected}"


class JointsPanel(Panel):
    """"Joints": per robot its joint table and one slider per joint (mm / degrees)."""

    def build(self) -> None:
        self.folder = self.gui.add_folder("Joints")
        self.handles: list[viser.GuiMarkdownHandle | viser.GuiSliderHandle] = []

    def rebuild(self) -> None:
        g = self.gui
        _remove_all(self.handles)
        with self.folder:
            for r in self.app.robots:
                r.table_md = g.add_markdown("")
                self.handles.append(r.table_md)
                r.sliders = {}
                q = r.engine.q
                for i, jid in enumerate(r.joints):
                    link = r.robot.links[jid]
                    kind = link.joint
                    lo, hi = formatting.slider_range(kind, link.limits, r.extent)
                    val = min(max(formatting.to_display(kind, q[i]), lo), hi)
                    step = 0.1 if kind == "prismatic" else 0.5
                    hint = ("motor: locks the joint while the loops solve the rest"
                            if link.actuated else "sets the joint")
                    s = g.add_slider(formatting.slider_label(link, r.prefix), min=lo, max=hi, step=step, initial_value=val,
                                     hint=hint)
                    r.sliders[jid] = s
                    self.handles.append(s)
                    self._on_slider(r, s, jid, kind, bool(link.actuated))

    def _on_slider(self, r: LiveRobot, s: viser.GuiSliderHandle, jid: int, kind: str, actuated: bool) -> None:
        @s.on_update
        async def _(event) -> None:
            if event.client_id is None:
                return  # our own display update
            try:
                if not self.app.allow(event.client_id, "joint"):
                    return
                shown = float(event.target.value)
                if not math.isfinite(shown):
                    return
                # a client may send any float: keep to the slider's range (an unlimited joint
                # locked at 1e298 rad could never move again: q + dq == q)
                value = formatting.from_display(kind, min(max(shown, float(s.min)), float(s.max)))
                r.slider_touched[jid] = time.monotonic()
                self.app.history.checkpoint("slider", [r], key=(r.name, jid))
                if actuated or r.has_loops:
                    # drive the mechanism by this joint: the other constraints follow
                    r.engine.set_passive(None, True)
                    r.engine.set_lock(jid, value)
                else:
                    r.engine.set_joint(jid, value)
                self.app.changed.set()
            except Exception:
                log.exception("slider joint %s", jid)

    def refresh(self, now: float) -> None:
        for r in list(self.app.robots):
            q = r.engine.q
            locks = r.engine.locks
            if r.table_md is not None:
                r.table_md.content = ((f"**{r.robot.name}**\n\n" if r.prefix else "")
                                      + formatting.joint_table(formatting.joint_rows(r.robot, r.joints, q, locks)))
            for i, jid in enumerate(r.joints):
                s = r.sliders.get(jid)
                if s is None or now - r.slider_touched.get(jid, -1e9) < 1.0:
                    continue
                kind = r.robot.links[jid].joint
                val = min(max(formatting.to_display(kind, q[i]), s.min), s.max)
                if not abs(s.value - val) <= 1e-3:  # (a NaN from a client is replaced too)
                    s.value = round(val, 3)


class ConstraintsPanel(Panel):
    """"Constraints": per constraint its sensor dropdown and its remove button."""

    def build(self) -> None:
        self.folder = self.gui.add_folder("Constraints")
        #: robot name -> its rows
        self.handles: dict[str, list[viser.GuiDropdownHandle | viser.GuiButtonHandle | viser.GuiCheckboxHandle]] = {}

    def rebuild(self) -> None:
        for r in self.app.robots:
            self.rebuild_robot(r)

    def rebuild_robot(self, r: LiveRobot) -> None:
        g = self.gui
        with self.app.build_lock:
            for c in r.constraints.values():
                c.gui = []
            _remove_all(self.handles.setdefault(r.name, []))
            with self.folder:
                for node, c in sorted(r.constraints.items()):
                    dd = g.add_dropdown(f"{r.prefix}constraint {node}", c.options, initial_value=c.choice)
                    rb = g.add_button(f"{r.prefix}remove {node}")
                    c.gui = [dd, rb]
                    self.handles[r.name] += [dd, rb]
                    self._on_row(r, node, dd, rb)
                    if c.runtime:  # a clicked gizmo: position goal unless turned into a full pose
                        fp = g.add_checkbox(r.prefix + goals.FULL_POSE_LABEL.format(node=node), c.rotation == 3,
                                            hint="also hold the link's orientation (rotation rings)")
                        self.handles[r.name].append(fp)
                        self._on_full_pose(r, node, fp)

    def _on_row(self, r: LiveRobot, node: int, dd: viser.GuiDropdownHandle, rb: viser.GuiButtonHandle) -> None:
        @dd.on_update
        async def _(event) -> None:
            if event.client_id is None:
                return
            value = str(event.target.value)
            if self.app.allow(event.client_id, "constraint"):
                r.set_choice(node, value)
            c = r.constraints.get(node)
            if c is not None and c.choice != value:  # not one of the options: show the real one
                event.target.value = c.choice
            self.app.changed.set()

        @rb.on_click
        async def _(event) -> None:
            if self.app.allow(event.client_id, "constraint"):
                threading.Thread(target=r.remove_constraint, args=(node,), daemon=True).start()

    def _on_full_pose(self, r: LiveRobot, node: int, fp: viser.GuiCheckboxHandle) -> None:
        @fp.on_update
        async def _(event) -> None:
            if event.client_id is None:
                return
            if self.app.allow(event.client_id, "constraint"):
                goals.set_full_pose(r, node, bool(event.target.value))
            else:  # not allowed: show what the gizmo is
                c = r.constraints.get(node)
                if c is not None:
                    event.target.value = c.rotation == 3
            self.app.changed.set()

    @staticmethod
    def show_choice(c: Constraint) -> None:
        if c.gui:
            c.gui[0].value = c.choice


class Panels:
    """The GUI panels in order, and the GUI thread refreshing them."""

    def __init__(self, app: PanelHost):
        self.app = app
        self.controls = ControlsPanel(app)
        self.display = DisplayPanel(app)
        self.singularity = SingularityPanel(app)
        self.status = StatusPanel(app)
        self.joints = JointsPanel(app)
        self.constraints = ConstraintsPanel(app)
        self.devices = DevicesPanel(app)
        self.panels: list[Panel] = [self.controls, self.display, self.singularity, self.status,
                                    self.joints, self.constraints, self.devices]

    def build(self) -> None:
        self.tabs = Tabs(self.app.server.gui)  # each panel in its tab (tabs.py)
        for p in self.panels:
            with self.tabs.tab(tab_of(p)):
                p.build()

    def add(self, panel: Panel) -> Panel:
        """Append a panel (built now in its tab, rebuilt and refreshed with the others)."""
        with self.tabs.tab(tab_of(panel)):
            panel.build()
        self.panels.append(panel)
        if self.app.robots:
            panel.rebuild()
        return panel

    def rebuild(self) -> None:
        """After the shown robots changed."""
        for p in self.panels:
            p.rebuild()

    def refresh(self, now: float, rate_hz: float | None = None) -> None:
        """Refresh the panels of `rate_hz` (None: every panel), each error logged."""
        for p in list(self.panels):
            if rate_hz is not None and p.rate_hz != rate_hz:
                continue
            p.last_refresh = now
            try:
                p.refresh(now)
            except Exception:
                log.exception("GUI refresh (%s)", type(p).__name__)

    def run(self, stop: threading.Event) -> None:
        """The GUI thread: each panel at its rate, off the publisher's path."""
        while not stop.wait(1.0 / max(p.rate_hz for p in list(self.panels))):
            now = time.monotonic()
            self.app.update_warnings(now)
            for p in list(self.panels):
                if now - p.last_refresh >= 1.0 / p.rate_hz:
                    p.last_refresh = now
                    try:
                        p.refresh(now)
                    except Exception:
                        log.exception("GUI refresh (%s)", type(p).__name__)
