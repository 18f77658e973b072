"""Progress of long operations, in the page (a viser progress bar) and in the terminal.

    with progress(server, "Loading meshes", total=len(files)) as p:
        for k, f in enumerate(files):
            ...
            p.update(k + 1, text=f.name)

The page shows a caption ("**Loading meshes** 3 of 12 · base.stl") above a progress bar
(striped and animated while the total is unknown) at the top of the GUI panel, from
`show_after` seconds on (an operation that ends sooner shows nothing) until the block ends;
the terminal gets a log line (logger "cinegen.progress", INFO) when the operation starts,
at most every `LOG_PERIOD_S` while it runs, and when it ends, with its duration. Nothing here
raises into the operation: a server that cannot take the handles only loses the display.
"""

from __future__ import annotations

import contextlib
import logging
import threading
import time
from typing import TYPE_CHECKING, Iterator

if TYPE_CHECKING:
    import viser

log = logging.getLogger("cinegen.progress")

#: Shortest time between two terminal lines of one operation, s.
LOG_PERIOD_S = 0.5
#: Shortest time between two page updates of one operation, s.
PAGE_PERIOD_S = 0.1
#: Operations shorter than this show nothing in the page, s.
SHOW_AFTER_S = 0.5
#: GUI order of the progress elements (smallest first: on top of the panel).
ORDER = -1000.0


class Progress:
    """The handle of one running operation (what `progress()` yields)."""

    def __init__(self, server, label: str, total: int | float | None = None,
                 show_after: float = SHOW_AFTER_S):
        self.server = server
        self.label = str(label)
        self.total = total
        self.done: float = 0
        self.text = ""
        self.started = time.monotonic()
        self._lock = threading.Lock()
        self._md = None
        self._bar = None
        self._closed = False
        self._last_log = self.started
        self._last_page = 0.0
        self._timer: threading.Timer | None = None
        log.info("%s ...", self.label)
        if show_after <= 0:
            self._show()
        else:
            self._timer = threading.Timer(show_after, self._show)
            self._timer.daemon = True
            self._timer.start()

    # -- what the operation calls ----------------------------------------------------------
    def update(self, done: int | float | None = None, total: int | float | None = None,
               text: str | None = None) -> None:
        """Report how far the operation is (`done` of `total`, a short `text`); cheap, any thread."""
        now = time.monotonic()
        with self._lock:
            if self._closed:
                return
            if done is not None:
                self.done = done
            if total is not None:
                self.total = total
            if text is not None:
                self.text = str(text)
            shown = self._md is not None
            page = shown and now - self._last_page >= PAGE_PERIOD_S
            if page:
                self._last_page = now
            term = now - self._last_log >= LOG_PERIOD_S
            if term:
                self._last_log = now
        if page:
            self._refresh()
        if term:
            log.info("%s: %s", self.label, self.caption(markdown=False))

    @property
    def fraction(self) -> float | None:
        """done / total in [0, 1], None while the total is unknown."""
        total = self.total
        if not total or total <= 0:
            return None
        return max(0.0, min(1.0, float(self.done) / float(total)))

    def caption(self, markdown: bool = True) -> str:
        parts = []
        if self.total:
            parts.append(f"{_count(self.done)} of {_count(self.total)}")
        if self.text:
            parts.append(self.text)
        tail = " · ".join(parts)
        head = f"**{self.label}**" if markdown else self.label
        return f"{head} {tail}".rstrip() if markdown else (tail or "running")

    # -- page --------------------------------------------------------------------------------
    def _show(self) -> None:
        with self._lock:
            if self._closed or self._md is not None:
                return
            try:
                g = self.server.gui
                frac = self.fraction
                self._md = g.add_markdown(self.caption(), order=ORDER)
                self._bar = g.add_progress_bar(100.0 * (frac if frac is not None else 1.0),
                                               animated=frac is None, color="blue", order=ORDER + 0.5)
                self._last_page = time.monotonic()
            except Exception:  # no page display, the terminal still has it
                log.debug("progress display", exc_info=True)
                self._md = self._bar = None

    def _refresh(self) -> None:
        with self._lock:
            md, bar = self._md, self._bar
            if md is None or bar is None:
                return
            try:
                frac = self.fraction
                md.content = self.caption()
                bar.animated = frac is None
                bar.value = 100.0 * (frac if frac is not None else 1.0)
            except Exception:
                log.debug("progress refresh", exc_info=True)

    def close(self, error: BaseException | None = None) -> None:
        """End the operation: take the page display down, log its outcome (idempotent)."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
            md, bar, self._md, self._bar = self._md, self._bar, None, None
            if self._timer is not None:
                self._timer.cancel()
        for h in (md, bar):
            if h is not None:
                try:
                    h.remove()
                except Exception:
                    log.debug("progress remove", exc_info=True)
        dt = time.monotonic() - self.started
        if error is None:
            log.info("%s done in %.1f s", self.label, dt)
        else:
            log.warning("%s failed after %.1f s: %s", self.label, dt, error)


@contextlib.contextmanager
def progress(server: viser.ViserServer | None, label: str, total: int | float | None = None,
             show_after: float = SHOW_AFTER_S) -> Iterator[Progress]:
    """Show the progress of the enclosed operation (see the module docstring). `server` may be
    None (terminal only)."""
    p = Progress(server if server is not None else _NoServer(), label, total, show_after)
    try:
        yield p
    except BaseException as exc:
        p.close(exc)
        raise
    else:
        p.close()


def show_in_terminal() -> None:
    """Print the progress lines on stderr when nothing set logging up (a command line such as
    `cinegen export` or `cinegen publish`; `cinegen serve` configures logging itself)."""
    if log.handlers or logging.getLogger().handlers:
        return
    handler = logging.StreamHandler()
    handler.setFormatter(logging.Formatter("%(message)s"))
    log.addHandler(handler)
    log.setLevel(logging.INFO)


class _NoServer:
    """A server without a page: every display call fails quietly (terminal only)."""

    @property
    def gui(self):
        raise RuntimeError("no page")


def _count(x) -> str:
    f = float(x)
    return str(int(f)) if f.is_integer() else f"{f:.1f}"
