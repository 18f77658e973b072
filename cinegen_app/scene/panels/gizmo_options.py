"""Gizmo options: Translate / Rotate per gizmo, the gizmo's frame (world or link) and snapping.

    Gizmo options (folder, Drive tab)
      Gizmo frame        world: the gizmo's arrows and rings are the world axes; link: the link's own
      Snap (mm)          0 = off; else a dragged target's position snaps to this grid of the frame
      Snap (deg)         0 = off; else the turn of a drag snaps to multiples of this angle
      Gizmo <node>       a folder per gizmo ("<robot> Gizmo <node>" with several robots) holding
        Translate        the gizmo's arrows and planes
        Rotate           the gizmo's rings (not for a position-only constraint)

viser's transform controls have no snapping and always show the axes of the node's orientation,
so both are done here (by hand) on the server: `snap_pose` filters every pose a client drags
before it reaches the gizmo's sensor (`ConstraintSet.pose_filter`), and in the world frame the
gizmo is shown unrotated (`ConstraintSet.display_pose`) and a drag's turn is applied to the
link's orientation at the drag's start.

Grids: the world grid is the world's coordinates (the scene's grid: a robot's base is at its
placement offset); the link grid is the link's frame at the start of the drag.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
import viser

from ...rotations import matrix_to_rotvec, rotvec_to_matrix
from .base import _remove_all

if TYPE_CHECKING:
    from ..constraints import Constraint
    from ..live import LiveRobot
    from .host import PanelHost

#: The "Gizmo frame" choices.
GIZMO_FRAMES = ("link", "world")


def snap_value(x: np.ndarray, step: float) -> np.ndarray:
    return np.round(np.asarray(x, dtype=float) / step) * step


def snap_pose(handle_T: np.ndarray, start_handle_R: np.ndarray, start_T: np.ndarray, frame: str,
              snap_m: float, snap_rad: float, offset=(0.0, 0.0, 0.0)) -> np.ndarray:
    """The target (base frame) of a dragged gizmo pose `handle_T`.

    start_handle_R: the gizmo's orientation when the drag started; start_T: the link's pose then;
    frame "world": the position snaps to the world grid (`offset`: the base's world position),
    "link": to the grid of `start_T`'s frame; the turn since the start (handle_R start_handle_R^T)
    is applied to the link's start orientation, its angle snapped to multiples of `snap_rad`."""
    T = np.eye(4)
    R_turn = handle_T[:3, :3] @ start_handle_R.T
    if snap_rad > 0.0:
        rv = matrix_to_rotvec(R_turn)
        angle = float(np.linalg.norm(rv))
        if angle > 1e-12:
            R_turn = rotvec_to_matrix(rv / angle * float(snap_value(angle, snap_rad)))
        else:
            R_turn = np.eye(3)
    T[:3, :3] = R_turn @ start_T[:3, :3]
    p = np.array(handle_T[:3, 3], dtype=float)
    if snap_m > 0.0:
        if frame == "world":
            off = np.asarray(offset, dtype=float)
            p = snap_value(p + off, snap_m) - off
        else:
            R0, p0 = start_T[:3, :3], start_T[:3, 3]
            p = p0 + R0 @ snap_value(R0.T @ (p - p0), snap_m)
    T[:3, 3] = p
    return T


class GizmoOptions:
    """The "Gizmo options" folder and the filters it gives every robot's ConstraintSet."""

    def __init__(self, app: PanelHost, order: float | None = None):
        self.app = app
        self.gui = app.server.gui
        self.order = order
        self.frame = "link"
        self.snap_m = 0.0
        self.snap_rad = 0.0
        self.handles: list[viser.GuiFolderHandle | viser.GuiCheckboxHandle] = []
        self.shown: tuple = ()  # (robot, node) of the rows shown
        self.starts: dict[tuple[str, int], tuple[np.ndarray, np.ndarray]] = {}
        self.translate: dict[tuple[str, int], bool] = {}
        self.rotate: dict[tuple[str, int], bool] = {}

    def build(self) -> None:
        g = self.gui
        self.folder = g.add_folder("Gizmo options", order=self.order, expand_by_default=False)
        with self.folder:
            self.frame_dd = g.add_dropdown("Gizmo frame", GIZMO_FRAMES, initial_value=self.frame,
                                           hint="the gizmo's axes: the link's own or the world's")
            self.snap_mm = g.add_number("Snap (mm)", 0.0, min=0.0, max=1000.0, step=0.5,
                                        hint="0 = off: a dragged target snaps to this grid of the gizmo frame")
            self.snap_deg = g.add_number("Snap (deg)", 0.0, min=0.0, max=180.0, step=0.5,
                                         hint="0 = off: a drag's turn snaps to multiples of this angle")

        @self.frame_dd.on_update
        async def _(event) -> None:
            if event.target.value in GIZMO_FRAMES:
                self.frame = str(event.target.value)
                for r in list(self.app.robots):
                    for node in list(r.constraints):
                        r.constraints.gizmo_poses.forget(r.constraints.gizmo_name(node))
                self.app.changed.set()
            else:
                event.target.value = self.frame

        @self.snap_mm.on_update
        async def _(event) -> None:
            self.snap_m = _non_negative(event.target.value) / 1000.0

        @self.snap_deg.on_update
        async def _(event) -> None:
            self.snap_rad = math.radians(_non_negative(event.target.value))

    # -- the filters ------------------------------------------------------------------------
    def wire(self, r: "LiveRobot") -> None:
        cs = r.constraints
        cs.pose_filter = lambda c, T, phase: self.filter(r, c, T, phase)
        cs.display_pose = lambda c, T: self.display(c, T)

    def filter(self, r: "LiveRobot", c: "Constraint", T: np.ndarray, phase: str) -> np.ndarray:
        key = (r.name, c.node)
        if phase == "start" or key not in self.starts:
            self.starts[key] = (T[:3, :3].copy(), np.array(r.engine.poses()[c.node], dtype=float))
        if self.frame == "link" and self.snap_m <= 0.0 and self.snap_rad <= 0.0:
            return T  # the gizmo's pose as it is
        start_R, start_T = self.starts[key]
        return snap_pose(T, start_R, start_T, self.frame, self.snap_m, self.snap_rad, r.offset)

    def display(self, c: "Constraint", T: np.ndarray) -> np.ndarray:
        if self.frame != "world":
            return T
        out = np.eye(4)
        out[:3, 3] = T[:3, 3]
        return out

    # -- the per-gizmo toggles --------------------------------------------------------------
    def rebuild(self) -> None:
        for r in list(self.app.robots):
            self.wire(r)
        self._rows()

    def refresh(self, now: float) -> None:
        if self._keys() != self.shown:
            self._rows()

    def _keys(self) -> tuple:
        return tuple((r.name, n) for r in list(self.app.robots) for n in sorted(r.constraints))

    def _rows(self) -> None:
        g = self.gui
        _remove_all(self.handles)
        self.shown = self._keys()
        with self.folder:
            for r in list(self.app.robots):
                for node in sorted(r.constraints):
                    c = r.constraints.get(node)
                    if c is None:
                        continue
                    key = (r.name, node)
                    # one folder per gizmo, its toggles labelled "Translate" and "Rotate"
                    sub = g.add_folder(f"{r.prefix}Gizmo {node}")
                    self.handles.append(sub)
                    with sub:
                        t = g.add_checkbox("Translate", self.translate.get(key, True),
                                           hint="the gizmo's arrows and planes")
                        self.handles.append(t)
                        self._toggle(r, c, t, "translate")
                        if c.rotation != 0:
                            ro = g.add_checkbox("Rotate", self.rotate.get(key, True), hint="the gizmo's rings")
                            self.handles.append(ro)
                            self._toggle(r, c, ro, "rotate")
                    self.apply(r, c)

    def _toggle(self, r: LiveRobot, c: Constraint, box: viser.GuiCheckboxHandle, which: str) -> None:
        @box.on_update
        async def _(event) -> None:
            getattr(self, which)[(r.name, c.node)] = bool(event.target.value)
            self.apply(r, c)

    def apply(self, r: LiveRobot, c: Constraint) -> None:
        """Show or hide the gizmo's arrows / rings."""
        h = c.handle
        if h is None:
            return
        key = (r.name, c.node)
        translate = self.translate.get(key, True)
        rotate = self.rotate.get(key, True) and c.rotation != 0
        h.disable_axes = not translate
        h.disable_sliders = not translate
        h.disable_rotations = not rotate


def _non_negative(value) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        return 0.0
    return v if math.isfinite(v) and v > 0.0 else 0.0
