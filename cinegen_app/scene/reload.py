"""Robot sources and live reload: loading a robot file (RAFF, URDF, xacro, a library robot) and watching it."""

from __future__ import annotations

import logging
import threading
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

log = logging.getLogger(__name__)

#: How often the shown file's modification time is checked, s.
WATCH_PERIOD_S = 1.0


@dataclass
class Source:
    """Where a document comes from: a `.raff`, `.urdf` or `.xacro` file (through `load_robot`, with
    `xacro_args`), a URDF library robot (`library`: a `cinegen_app.urdf.library` name, loaded with
    its tool gizmo; `path` is its URDF), or an already parsed document (`doc`, no path)."""

    label: str
    path: Path | None
    doc: Any = None
    mtime: float = 0.0
    xacro_args: dict[str, str] = field(default_factory=dict)
    library: str | None = None

    def stamp(self) -> None:
        """Note the file's modification time (when not known yet)."""
        if self.path is not None and not self.mtime:
            try:
                self.mtime = self.path.stat().st_mtime
            except OSError:
                pass

    def load(self):
        """A fresh Document from the file (RaffError / OSError propagate); nothing is kept."""
        if self.library is not None:
            from ..urdf.library import load_library_robot
            return load_library_robot(self.library)
        from ..loading import load_robot
        return load_robot(self.path, self.xacro_args)

    def parse(self):
        """Load the file (RaffError propagates); the document and its mtime are kept."""
        mtime = self.path.stat().st_mtime
        doc = self.load()
        self.doc, self.mtime = doc, mtime
        return doc

    def modified(self) -> bool:
        """Whether the file changed since it was last read (False when it cannot be read)."""
        if self.path is None:
            return False
        try:
            return self.path.stat().st_mtime != self.mtime
        except OSError:
            return False


class FileWatcher:
    """The watcher thread: calls `on_change(src)` when the current source's file changed."""

    def __init__(self, current: Callable[[], Source | None], on_change: Callable[[Source], Any],
                 stop: threading.Event):
        self.current = current
        self.on_change = on_change
        self.stop = stop

    def run(self) -> None:
        while not self.stop.wait(WATCH_PERIOD_S):
            src = self.current()
            if src is not None and src.modified():
                try:
                    self.on_change(src)
                except Exception:
                    log.exception("reload %s", src.path)
