"""The panel's tab group: one tab per subject, and the place above the tabs for what every tab needs (Stop).

    [Stop]                                   a red Stop per robot link, above the tabs
    Drive | Robot link | Task | Safety | Record | Plots | Info

A tab exists once something is put into it (`Robot link` only with a robot link, `Task` only
when a task panel adds itself); tabs always keep the order of `TAB_ORDER`, whenever they are
made. A panel says where it goes with its class attribute `tab` (a name of `TAB_ORDER`, or a
new name: after the known ones), else `PANEL_TABS` by class name, else `Info`. Any code can put
GUI elements into a tab:

    with app.panels.tabs.tab("Task"):
        folder = app.server.gui.add_folder("Tasks")

and above the tabs (`with tabs.above() as order: gui.add_button(..., order=order)`).
"""

from __future__ import annotations

import itertools
import threading
from contextlib import contextmanager
from typing import Iterator

import viser

from .. import viser_private

#: The tabs, in this order.
TAB_ORDER = ("Drive", "Robot link", "Task", "Safety", "Record", "Plots", "Info")
#: Where the app's panels go (a panel's own `tab` attribute wins).
PANEL_TABS = {
    "ControlsPanel": "Drive", "DrivePanel": "Drive", "ConstraintsPanel": "Drive", "DevicesPanel": "Drive",
    "RobotPanel": "Robot link",
    "SingularityPanel": "Safety", "SingularityAheadPanel": "Safety", "CollisionPanel": "Safety",
    "TaskPanel": "Task",
    "RecordingPanel": "Record",
    "PlotsPanel": "Plots",
    "DisplayPanel": "Info", "StatusPanel": "Info", "JointsPanel": "Info",
}
DEFAULT_TAB = "Info"


def tab_of(panel) -> str:
    """The tab a panel goes into."""
    return getattr(panel, "tab", None) or PANEL_TABS.get(type(panel).__name__, DEFAULT_TAB)


class Tabs:
    """The tab group at the top of the panel (made on the first `tab()`)."""

    def __init__(self, gui: viser.GuiApi):
        self.gui = gui
        self.group: viser.GuiTabGroupHandle | None = None
        self.tabs: dict[str, viser.GuiTabHandle] = {}
        self.lock = threading.RLock()
        self._above = itertools.count(1)

    def _group(self) -> viser.GuiTabGroupHandle:
        if self.group is None:
            with viser_private.gui_container(self.gui, "root"):
                self.group = self.gui.add_tab_group()
        return self.group

    def get(self, name: str) -> viser.GuiTabHandle:
        """The tab `name` (made, in its place, when it does not exist yet)."""
        with self.lock:
            t = self.tabs.get(name)
            if t is None:
                group = self._group()
                t = self.tabs[name] = group.add_tab(name)
                known = {n: i for i, n in enumerate(TAB_ORDER)}
                viser_private.order_tabs(group, lambda label: known.get(label, len(TAB_ORDER)))
            return t

    @contextmanager
    def tab(self, name: str) -> Iterator[viser.GuiTabHandle]:
        """New GUI elements of this thread go into tab `name` inside the block."""
        t = self.get(name)
        with viser_private.gui_container(self.gui, viser_private.tab_container_id(t)):
            yield t

    @contextmanager
    def above(self) -> Iterator[float]:
        """New GUI elements of this thread go above the tabs inside the block; yields an
        `order` to give them (below the group's, in the order asked)."""
        with self.lock:
            base = float(self._group().order)
            order = base - 1.0 + next(self._above) * 1e-3
        with viser_private.gui_container(self.gui, "root"):
            yield order

    def names(self) -> list[str]:
        """The tab labels, in their order on the page."""
        with self.lock:
            return [] if self.group is None else viser_private.tab_labels(self.group)
