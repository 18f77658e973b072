"""What the panels use of the app, as a protocol: `PanelHost`.

Every panel is given the app (`Panel(app)`); it names it `PanelHost` instead of
`scene.app.App`, which imports the panels (a cycle otherwise). `App` has every member listed
here (tests/app/test_scene_seams.py); a new panel that needs more of the app adds the member
here first. A panel that reads another panel goes through `PanelsView` (the panel set as the
panels see it: the top controls, the Singularity folder, the tabs), not through `core.Panels`,
which imports the panel modules.

    PanelHost     DrawingHost (server, publisher, changed, show_meshes, show_geom)
                  + show_frames, robots, sources, current, rejected, build_lock, stop_event,
                  history, jogger, camera, recording, plots, panels,
                  allow(), select(), apply_visibility(), update_warnings()
"""

from __future__ import annotations

import threading
from typing import TYPE_CHECKING, Protocol

from ..drawing.host import DrawingHost

if TYPE_CHECKING:
    import viser

    from ...record.session import SessionRecorder
    from ..drawing.camera import Camera
    from ..history import History
    from ..jog import Jogger
    from ..live import LiveRobot
    from ..reload import Source
    from ..charts.plots import Plots
    from .tabs import Tabs


class ControlsView(Protocol):
    """The top controls (`core.ControlsPanel`) as another panel sees them."""

    @property
    def free(self) -> viser.GuiButtonHandle: ...  # the panels below it take their order from it

    @property
    def reset(self) -> viser.GuiButtonHandle: ...  # "Reset to home" (its click is recorded)


class SingularityView(Protocol):
    """The Singularity panel (`core.SingularityPanel`) as another panel sees it."""

    @property
    def folder(self) -> viser.GuiFolderHandle: ...  # the look-ahead's mode dropdown goes into it


class PanelsView(Protocol):
    """The panel set (`core.Panels`) as a panel sees it."""

    @property
    def controls(self) -> ControlsView: ...

    @property
    def singularity(self) -> SingularityView: ...

    @property
    def tabs(self) -> Tabs: ...


class PanelHost(DrawingHost, Protocol):
    """The app as a panel sees it."""

    show_frames: bool  # the Display checkboxes (with show_meshes, show_geom)
    robots: list[LiveRobot]  # the robots shown
    sources: list[Source]  # the Robot dropdown
    current: Source | None  # the source shown
    rejected: int  # client poses rejected (Diagnostics)
    build_lock: threading.RLock  # the robots are not rebuilt while held
    stop_event: threading.Event  # set when the app closes
    history: History  # undo / redo
    jogger: Jogger
    camera: Camera  # camera_R for camera-frame sensors
    recording: SessionRecorder

    @property
    def plots(self) -> Plots: ...  # the Plots folder (made by the Plots panel)

    @property
    def panels(self) -> PanelsView: ...

    def allow(self, client_id: int | None, action: str, node: int | None = None) -> bool: ...

    def select(self, src: Source) -> None: ...

    def apply_visibility(self) -> None: ...

    def update_warnings(self, now: float) -> None: ...
