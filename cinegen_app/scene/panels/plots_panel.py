"""The "Plots" panel of the app: the live charts (plots.py) over the shown robots.

`PlotsPanel` is a `Panel` (panels.py): `build()` adds the "Plots" folder and its `Plots`,
`rebuild()` gives it one `EngineSource` per live robot (σ_min and its warning threshold as
the Singularity panel measures them), `start()` / `close()` run and stop the plot thread.
A live robot with a robot link gets the measured joints drawn too (`measured_of`).
"""

from __future__ import annotations

import logging
from typing import TYPE_CHECKING, Callable

import numpy as np

from . import formatting
from .base import Panel
from ..charts.plots import EngineSource, Plots

if TYPE_CHECKING:
    from ..live import LiveRobot

log = logging.getLogger(__name__)


def measured_of(r: "LiveRobot") -> Callable[[], np.ndarray | None] | None:
    """The measured joints of `r` (SI, the engine's joint order) when it has a robot link, else None.

    The link is `r.link` (a `cinegen_app.robot.RobotLink`) or the one of `r.teleop`; its status
    holds the measured joints of the columns it commands (`limits.index`, None: all); the
    other columns (a parallel robot's passive joints) are the engine's, which computes them."""
    link = getattr(r, "link", None) or getattr(getattr(r, "teleop", None), "link", None)
    if link is None:
        return None

    def measured() -> np.ndarray | None:
        m = link.status().measured
        if m is None:
            return None
        index = getattr(getattr(link, "limits", None), "index", None)
        if index is None:
            return np.asarray(m, dtype=float)
        q = np.asarray(r.engine.q, dtype=float)
        q[index] = m
        return q
    return measured


def plot_source(r: "LiveRobot") -> EngineSource:
    """What the charts read of live robot `r`."""
    def sigma():
        smin, _, _ = r.singularity()
        return smin, formatting.AMBER_FRACTION * r.sing.sigma_now
    return EngineSource(r.engine, r.robot, measured=measured_of(r), sigma=sigma)


class PlotsPanel(Panel):
    """"Plots": the charts of the selected robot (plots.py)."""

    def build(self) -> None:
        self.plots = Plots(self.app.server, folder=self.gui.add_folder("Plots"))

    def rebuild(self) -> None:
        self.plots.set_sources({r.name: plot_source(r) for r in self.app.robots})

    def start(self) -> None:
        self.plots.start()

    def close(self) -> None:
        self.plots.close()
