"""Robot sources and live reload: parsing a RAFF file and watching it for changes."""

from __future__ import annotations

import logging
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

log = logging.getLogger(__name__)

#: How often the shown file's modification time is checked, s.
WATCH_PERIOD_S = 1.0


@dataclass
class Source:
    """Where a document comes from: a RAFF file (or an already parsed document)."""

    label: str
    path: Path | None
    doc: Any = None
    mtime: float = 0.0

    def stamp(self) -> None:
        """Note the file's modification time (when not known yet)."""
        if self.path is not None and not self.mtime:
            try:
                self.mtime = self.path.stat().st_mtime
            except OSError:
                pass

    def parse(self):
        """Parse the file (RaffError propagates); the document and its mtime are kept."""
        from .. import load_raff

        mtime = self.path.stat().st_mtime
        doc = load_raff(self.path)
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
