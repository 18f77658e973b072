"""The solver's preparation at server start: kernels compiled or loaded in the background, with progress.

The robots are drawn and dragged from the first second: until the kernels are ready the solver
runs them as plain Python (`kinematics.kernels.plain`), at the rate that allows. The progress
shows on stderr and in the page ("preparing solver… 3/5 · solver solve · running at
60 Hz")."""

from __future__ import annotations

import logging
import sys
import threading
import time
from collections.abc import Callable, Sequence

log = logging.getLogger("cinegen.serve")

#: How often the page's line is refreshed while the kernels compile (the engine rate changes), s.
REFRESH_S = 1.0


class Preparation:
    """`engine.prepare.prepare(progress, phases=...)` in a thread started by `start()`; `show_in(server)`
    puts "preparing solver…" with a progress bar into the page until the kernels are ready, then
    takes it down (`rate()`, when given, is the engine rate shown beside it). `add("collision")`
    prepares another phase after the first ones (once). A failure is logged, never raised: the
    kernels then compile on first use."""

    def __init__(self, stream=None, rate: Callable[[], float | None] | None = None):
        self.stream = stream if stream is not None else sys.stderr
        self.rate = rate
        self.state = (0, 1, "starting")
        self.seconds: float | None = None
        self.error: BaseException | None = None
        self._handles: tuple | None = None
        self._lock = threading.Lock()
        self._phases: list[str] = []
        self._before: dict[str, Callable[[], None]] = {}
        self._done = threading.Event()
        self._thread: threading.Thread | None = None
        self._t0 = time.perf_counter()

    def start(self, phases: Sequence[str] | None = None,
              before: dict[str, Callable[[], None]] | None = None) -> "Preparation":
        """Prepare `phases` (default `APP_ORDER`) in the background; `before[phase]()` is called
        once before that phase (`engine.prepare.prepare`)."""
        from ..engine.prepare import APP_ORDER
        self._before = dict(before or {})
        self._phases = [p for p in (APP_ORDER if phases is None else phases)]
        self._t0 = time.perf_counter()
        self._thread = threading.Thread(target=self._run, name="cinegen-prepare", daemon=True)
        self._thread.start()
        return self

    def add(self, phase: str) -> None:
        """Prepare `phase` too: after the running ones, or at once in a new thread when done."""
        with self._lock:
            if phase in self._phases:
                return
            self._phases.append(phase)
            restart = self._done.is_set()
            if restart:
                self._done.clear()
        if restart:
            self._thread = threading.Thread(target=self._run, name="cinegen-prepare", daemon=True)
            self._thread.start()

    def _progress(self, done: int, total: int, label: str) -> None:
        self.state = (done, total, label)
        if done < total:
            print(f"preparing solver… {done}/{total} {label}", file=self.stream, flush=True)
        self._show()

    def _run(self) -> None:
        from ..engine.prepare import prepare
        prepared: list[str] = []
        while True:
            with self._lock:
                todo = [p for p in self._phases if p not in prepared]
                if not todo:
                    self.seconds = time.perf_counter() - self._t0
                    self._done.set()
                    break
            try:
                prepare(self._progress, phases=todo, before=self._before)
            except Exception as exc:  # the kernels compile on first use instead
                self.error = exc
                log.warning("preparing the solver failed: %s: %s", type(exc).__name__, exc)
                from ..kinematics.kernels import plain
                for group in plain.GROUPS:  # do not leave the solver running as plain Python
                    plain.mark_ready(group)
            prepared += todo
        self._take_down()
        if self.error is None:
            print(f"solver ready ({self.seconds:.1f} s)", file=self.stream, flush=True)

    def text(self) -> str:
        done, total, label = self.state
        out = f"**preparing solver…** {done}/{total} · {label}"
        rate = self.rate() if self.rate is not None else None
        if rate:
            out += f" · running at {rate:.0f} Hz meanwhile"
        return out

    def _show(self) -> None:
        with self._lock:
            if self._handles is None:
                return
            md, bar = self._handles
            done, total, _ = self.state
            try:
                md.content = self.text()
                bar.value = min(100.0, 100.0 * done / max(total, 1))
            except Exception:  # a closing server: the terminal still shows the progress
                pass

    def _refresh(self) -> None:
        while not self._done.wait(REFRESH_S):
            self._show()

    def show_in(self, server) -> None:
        """Show the progress in the page (a markdown line and a progress bar) until ready."""
        with self._lock:
            if not self._done.is_set() and self._handles is None:
                self._handles = (server.gui.add_markdown(self.text()),
                                 server.gui.add_progress_bar(0.0, animated=True))
                threading.Thread(target=self._refresh, name="cinegen-prepare-page", daemon=True).start()
        self._show()

    def _take_down(self) -> None:
        with self._lock:
            handles, self._handles = self._handles, None
        for h in handles or ():
            try:
                h.remove()
            except Exception:
                pass

    @property
    def ready(self) -> bool:
        return self._done.is_set()

    def wait(self, timeout: float | None = None) -> float | None:
        """Block until prepared (the page's progress is then down); the seconds it took (None:
        still running after `timeout`)."""
        if not self._done.wait(timeout):
            return None
        if self._thread is not None:
            self._thread.join(timeout)
        return self.seconds
