"""The Drive tab's own controls: Undo / Redo (buttons and hotkeys), the "Jog" folder and the "Gizmo options" folder.

    Undo  Redo                 the pose before / after the last step (history.py); Ctrl+Z, Ctrl+Shift+Z
    Jog (folder)
      Jog frame                world | base | tool
      Jog speed (%)            of LINEAR_SPEED_MAX / ANGULAR_SPEED_MAX and of each joint's velocity limit
      Jog step                 continuous | 1 mm / 1° | 10 mm / 10°
      +X −X +Y −Y +Z −Z        the dragged link (or the first gizmo): hold to move, or one step a click
      +Rx −Rx +Ry −Ry +Rz −Rz
      Jog joints (folder)      J1 + J1 − ... per joint (with several robots, "<robot> J1 +"; the motors of a closed loop)
    Gizmo options (folder)     gizmo_options.py

A held button sends hold messages (viser's `on_hold`, HOLD_HZ): jog.py moves the target while
they come and stops the robot when they stop. Every press is checked by `App.allow` ("gizmo"
for Cartesian jogs, "joint" for joint jogs, "reset" for Undo / Redo).
"""

from __future__ import annotations

import logging
from typing import TYPE_CHECKING

import viser

from .. import jog
from .gizmo_options import GizmoOptions
from .base import Panel, _remove_all

if TYPE_CHECKING:
    from ..live import LiveRobot

log = logging.getLogger(__name__)


class DrivePanel(Panel):
    """Undo / Redo, jogging and the gizmo options (see the module docstring)."""

    tab = "Drive"

    def build(self) -> None:
        app, g = self.app, self.gui
        self.jogger = app.jogger
        self.history = app.history
        try:  # right under the robot's controls ("free")
            order = float(app.panels.controls.free.order) + 0.01
        except (AttributeError, TypeError, ValueError):
            order = None
        self.undo = g.add_button("Undo", hint="back to the pose before the last drag, jog, slider or Reset",
                                 order=order, disabled=True)
        self.redo = g.add_button("Redo", hint="repeat the step undone", order=None if order is None else order + 0.001,
                                 disabled=True)
        self._history_buttons()
        self.folder = g.add_folder("Jog", order=None if order is None else order + 0.002)
        with self.folder:
            self.frame = g.add_dropdown("Jog frame", jog.FRAMES, initial_value=self.jogger.frame,
                                        hint="world / robot base axes, or the jogged link's own axes")
            self.speed = g.add_slider("Jog speed (%)", min=1, max=100, step=1,
                                      initial_value=round(self.jogger.speed * 100),
                                      hint="of 250 mm/s, 45°/s and each joint's velocity limit")
            self.step = g.add_dropdown("Jog step", tuple(jog.STEPS), initial_value=self.jogger.step_label,
                                       hint="continuous: move while held; else one exact step a click")
            self.buttons: list[viser.GuiButtonHandle] = []
            for axis in jog.AXES:
                for sign in (+1, -1):
                    b = g.add_button(jog.button_label(axis, sign))
                    self.buttons.append(b)
                    self._cartesian(b, axis, sign)
        self.joint_handles: list[viser.GuiFolderHandle | viser.GuiButtonHandle] = []
        self._settings()
        self.options = GizmoOptions(app, order=None if order is None else order + 0.003)
        self.options.build()

    # -- callbacks --------------------------------------------------------------------------
    def _history_buttons(self) -> None:
        app = self.app

        def undo(event) -> None:
            if app.allow(event.client_id, "reset"):
                self.jogger.end()
                app.history.undo()

        def redo(event) -> None:
            if app.allow(event.client_id, "reset"):
                self.jogger.end()
                app.history.redo()

        self.undo.on_click(undo)
        self.redo.on_click(redo)
        g = self.gui
        try:  # hotkeys (viser's command palette)
            self.undo_command = g.add_command("Undo", description="undo the last move", hotkey="Z",
                                              modifier="cmd/ctrl")
            self.redo_command = g.add_command("Redo", description="redo the move undone", hotkey="Z",
                                              modifier="cmd/ctrl+shift")
            self.undo_command.on_trigger(undo)
            self.redo_command.on_trigger(redo)
        except Exception:  # a viser without commands: the buttons remain
            log.debug("no command hotkeys", exc_info=True)
        self.history.on_change = self._show_history

    def _show_history(self) -> None:
        h = self.history
        self.undo.disabled = not h.undo_stack
        self.redo.disabled = not h.redo_stack

    def _settings(self) -> None:
        jg = self.jogger

        @self.frame.on_update
        async def _(event) -> None:
            if event.target.value in jog.FRAMES:
                jg.frame = str(event.target.value)
            else:
                event.target.value = jg.frame

        @self.speed.on_update
        async def _(event) -> None:
            try:
                v = float(event.target.value)
            except (TypeError, ValueError):
                return
            if v == v:  # not NaN
                jg.speed = min(max(v, 1.0), 100.0) / 100.0

        @self.step.on_update
        async def _(event) -> None:
            if event.target.value in jog.STEPS:
                jg.end()
                jg.step_label = str(event.target.value)
            else:
                event.target.value = jg.step_label

    def _allowed(self, client_id, action: str) -> bool:
        picked = self.jogger.pick() if action == "gizmo" else None
        node = picked[1] if picked else None
        return bool(self.app.allow(client_id, action, node))

    def _cartesian(self, b: viser.GuiButtonHandle, axis: str, sign: int) -> None:
        jg = self.jogger

        async def click(event) -> None:
            if jg.step_size() is not None and self._allowed(event.client_id, "gizmo"):
                jg.step(axis, sign)

        async def hold(event) -> None:
            if jg.step_size() is None and self._allowed(event.client_id, "gizmo"):
                jg.hold(axis, sign)

        b.on_click(click)
        b.on_hold(hold, callback_hz=jog.HOLD_HZ)

    def _joint(self, b: viser.GuiButtonHandle, r: LiveRobot, i: int, sign: int) -> None:
        jg = self.jogger

        async def click(event) -> None:
            if jg.step_size() is not None and self._allowed(event.client_id, "joint"):
                jg.joint_step(r, i, sign)

        async def hold(event) -> None:
            if jg.step_size() is None and self._allowed(event.client_id, "joint"):
                jg.joint_hold(r, i, sign)

        b.on_click(click)
        b.on_hold(hold, callback_hz=jog.HOLD_HZ)

    # -- per robot --------------------------------------------------------------------------
    def rebuild(self) -> None:
        """The joint buttons of the robots shown."""
        g = self.gui
        _remove_all(self.joint_handles)
        with self.folder:
            joints = g.add_folder("Jog joints", expand_by_default=False)
            self.joint_handles.append(joints)
        with joints:
            for r in self.app.robots:
                motors = [i for i, jid in enumerate(r.joints) if r.robot.links[jid].actuated]
                for i in (motors if r.has_loops and motors else range(len(r.joints))):
                    for sign in (+1, -1):
                        b = g.add_button(jog.joint_label(i, sign, r.prefix))
                        self.joint_handles.append(b)
                        self._joint(b, r, i, sign)
        self.options.rebuild()
        self._show_history()

    def refresh(self, now: float) -> None:
        self.options.refresh(now)
