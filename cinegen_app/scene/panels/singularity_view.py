"""Singularities ahead in the scene: the dragged link's manipulability ellipsoid, the predicted singular direction, the mode.

A `SingularityAheadPanel` (GUI thread, `RATE_HZ`): for each robot the dragged node's task
Jacobian in the base frame (`safety.guard.task_jacobian_base`: loop-constrained for parallel
robots), the drag velocity from the target history (`safety.DragVelocity`), the prediction
(`safety.predict_singularity`), handed to the engine's `SingularityGuard` which scales each drag
increment in the chosen mode. The "Singularity" panel shows `LiveRobot.singularity_ahead`
("singular in 0.8 s / 45 mm") and turns its bar amber while the predicted time is under
`WARN_TIME_S`. Scene nodes, base frame, at the dragged link:

    /robots/<robot>/singularity/ellipsoid            translation ellipsoid (longest axis ELLIPSOID_LENGTH)
    /robots/<robot>/singularity/ellipsoid_rotation   rotation ellipsoid (full-pose targets)
    /robots/<robot>/singularity/arrow                the singular direction u_min (when approaching)
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import trimesh
import viser

from ...kinematics import Solver
from ...rotations import matrix_to_quat_wxyz
from ...safety import MODES, DragVelocity, SingularityGuard, manipulability_ellipsoid, predict_singularity
from ...safety.guard import HARD, task_jacobian_base
from ..drawing.collision_view import remove_quietly
from .base import Panel

if TYPE_CHECKING:
    from ..live import LiveRobot
    from .host import PanelHost

log = logging.getLogger(__name__)

RATE_HZ = 5.0
#: The bar turns amber when the singular configuration is predicted within this time, s.
WARN_TIME_S = 1.5
#: Look-ahead horizon of the prediction, s.
HORIZON_S = 2.0
#: Drawn length of the ellipsoid's longest semi-axis, m.
ELLIPSOID_LENGTH = 0.08
ELLIPSOID_COLOR = (120, 200, 120)
ROTATION_COLOR = (160, 120, 220)
ARROW_COLOR = (255, 150, 0)
#: The mode dropdown's label (its options are exactly `safety.MODES`).
MODE_LABEL = "Near a singularity"


@dataclass
class Ahead:
    """What the Singularity panel shows of one robot."""

    node: int | None
    time: float  # s to the predicted singular configuration (inf: none ahead)
    distance: float  # drag distance to it (m, or rad for a pure rotation drag)
    sigma_min: float
    warn: bool  # predicted within WARN_TIME_S (amber)

    @property
    def text(self) -> str:
        if self.node is None:
            return ""
        if self.time == 0.0:
            return f"node {self.node}: **at the singular configuration** (σ_min {self.sigma_min:.3g})"
        if not math.isfinite(self.time):
            return f"node {self.node}: no singular configuration ahead"
        return f"node {self.node}: singular in {self.time:.1f} s / {self.distance * 1000:.0f} mm"


def _unit_sphere():
    return trimesh.creation.icosphere(subdivisions=2, radius=1.0)


class SingularityAheadPanel(Panel):
    """The mode dropdown (in the Singularity folder) and every robot's look-ahead and drawings."""

    rate_hz = RATE_HZ

    def __init__(self, app: PanelHost):
        super().__init__(app)
        self.mode = MODES[0]
        #: robot name -> (guard, drag history, drawn handles by key: ellipsoid(s), arrow)
        self.state: dict[str, tuple[SingularityGuard, DragVelocity, dict[str, viser.MeshHandle | viser.ArrowsHandle]]] = {}
        self.sphere = _unit_sphere()
        self.radii: dict[tuple[str, str], np.ndarray] = {}  # drawn ellipsoid radii (redrawn on change)
        self.closers: dict[str, Solver] = {}  # robot name -> the look-ahead's loop-closing solver

    def build(self) -> None:
        folder = getattr(self.app.panels.singularity, "folder", None)
        ctx = folder if folder is not None else self.gui.add_folder("Singularity ahead")
        with ctx:
            self.dropdown = self.gui.add_dropdown(MODE_LABEL, MODES, initial_value=self.mode,
                                                  hint="what the solver does near a singular configuration")

        @self.dropdown.on_update
        async def _(event) -> None:
            value = str(event.target.value)
            if value not in MODES or not self.app.allow(event.client_id, "singularity"):
                event.target.value = self.mode
                return
            self.set_mode(value)

    def set_mode(self, mode: str) -> None:
        if mode not in MODES:
            raise ValueError(f"singularity mode must be one of {MODES}, not {mode!r}")
        self.mode = mode
        for guard, _, _ in self.state.values():
            guard.mode = mode

    def rebuild(self) -> None:
        for _, _, handles in self.state.values():
            remove_quietly(handles.values())
        self.state.clear()
        self.radii.clear()
        self.closers.clear()
        for r in list(self.app.robots):
            guard = SingularityGuard(r.kin, r.engine.solver, mode=self.mode, period=r.engine.period)
            r.engine.set_step_guard(guard)
            r.singularity_ahead = Ahead(None, math.inf, math.inf, math.nan, False)
            self.state[r.name] = (guard, DragVelocity(), {})

    def refresh(self, now: float) -> None:
        for r in list(self.app.robots):
            st = self.state.get(r.name)
            if st is None:
                continue
            try:
                self._robot(r, *st)
            except Exception:
                log.exception("singularity look-ahead of %s", r.name)

    def _robot(self, r: LiveRobot, guard: SingularityGuard, history: DragVelocity,
               handles: dict[str, viser.MeshHandle | viser.ArrowsHandle]) -> None:
        c = None
        node = r.constraints.dragged
        if node is not None:
            c = r.constraints.by_node.get(node)
        target = r.engine.target(node) if c is not None else None
        if target is None:
            guard.update(None)
            history.clear()
            r.singularity_ahead = Ahead(None, math.inf, math.inf, math.nan, False)
            for h in handles.values():
                h.visible = False
            return
        rows = 3 if c.rotation == 0 else 6
        history.add(time.monotonic(), target)
        q = r.engine.q
        jac = lambda x: task_jacobian_base(r.kin, x, node, rows)  # noqa: E731
        xdot = history.velocity(rows)
        correct = None
        if r.kin.loops:
            # a solver of its own: the engine's keeps its packed targets and workspace for its step
            solver = self.closers.get(r.name)
            if solver is None or solver.kin is not r.kin:
                solver = self.closers[r.name] = Solver(r.kin)
            correct = lambda x: solver.solve(x, {}, max_iterations=5, avoid=False).q  # noqa: E731
        pred = predict_singularity(jac, q, xdot, guard.hard, horizon=HORIZON_S, steps=10, damping=0.05,
                                   correct=correct)
        guard.update(node, pred, rows)
        r.singularity_ahead = Ahead(node, pred.time, pred.distance, pred.sigma_min,
                                    pred.time < WARN_TIME_S)
        pose = r.engine.poses()[node]
        J = jac(q)
        self._ellipsoid(r, handles, "ellipsoid", manipulability_ellipsoid(J, "translation", ELLIPSOID_LENGTH),
                        pose, ELLIPSOID_COLOR)
        if rows == 6:
            self._ellipsoid(r, handles, "ellipsoid_rotation",
                            manipulability_ellipsoid(J, "rotation", 0.6 * ELLIPSOID_LENGTH), pose, ROTATION_COLOR)
        elif "ellipsoid_rotation" in handles:
            handles["ellipsoid_rotation"].visible = False
        self._arrow(r, handles, pose, pred)

    def _ellipsoid(self, r: LiveRobot, handles: dict[str, viser.MeshHandle | viser.ArrowsHandle], key: str, ell,
                   pose: np.ndarray, color) -> None:
        v = self.sphere.vertices * ell.display_radii  # axes frame, then rotated by `axes`
        name = f"{r.root}/singularity/{key}"
        old = handles.get(key)
        radii = self.radii.get((r.name, key))
        if old is None or radii is None or np.abs(radii - ell.display_radii).max() > 1e-3 * ELLIPSOID_LENGTH:
            if old is not None:
                old.remove()
            handles[key] = self.app.server.scene.add_mesh_simple(name, v, self.sphere.faces, color=color,
                                                                 opacity=0.35, cast_shadow=False,
                                                                 receive_shadow=False)
            self.radii[(r.name, key)] = ell.display_radii.copy()
        h = handles[key]
        h.position = tuple(float(x) for x in pose[:3, 3])
        h.wxyz = tuple(float(x) for x in matrix_to_quat_wxyz(ell.axes))
        h.visible = True

    def _arrow(self, r: LiveRobot, handles: dict[str, viser.MeshHandle | viser.ArrowsHandle], pose: np.ndarray,
               pred) -> None:
        u = np.asarray(pred.direction[:3], dtype=float)
        show = pred.approaching and math.isfinite(pred.time) and np.linalg.norm(u) > 1e-9
        h = handles.get("arrow")
        if show:
            p0 = pose[:3, 3]
            p1 = p0 + 1.5 * ELLIPSOID_LENGTH * u / np.linalg.norm(u)
            if h is not None:
                h.remove()
            handles["arrow"] = self.app.server.scene.add_arrows(
                f"{r.root}/singularity/arrow", np.stack([p0, p1])[None], ARROW_COLOR,
                shaft_radius=0.004, head_radius=0.01, head_length=0.02)
        elif h is not None:
            h.visible = False
