"""The panel base class and the GUI refresh rates, below every panel module.

A panel is a `Panel`: `build()` once at start (in GUI order), `rebuild()` after the shown
robots changed, `refresh(now)` every 1/`rate_hz` s in the GUI thread. It is given the app as
a `PanelHost` (host.py): the members of `App` the panels use, so that no panel imports
`scene.app`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from .host import PanelHost

#: Refresh rate of the texts (joint table, status, singularity), Hz.
GUI_RATE_HZ = 5.0
#: Refresh rate of the serial devices' status texts, Hz.
DEVICE_RATE_HZ = 2.0


def _remove_all(handles: list) -> None:
    """Remove every GUI or scene handle of `handles` (one already gone is skipped); empty it."""
    for h in handles:
        try:
            h.remove()
        except Exception:
            pass
    handles.clear()


class Panel:
    """One part of the GUI (see the module docstring)."""

    rate_hz = GUI_RATE_HZ

    def __init__(self, app: PanelHost):
        self.app = app
        self.gui = app.server.gui
        self.last_refresh = 0.0

    def build(self) -> None:
        pass

    def rebuild(self) -> None:
        pass

    def refresh(self, now: float) -> None:
        pass
