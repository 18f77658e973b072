"""The solver's preparation at server start: kernels compiled or loaded in the background, with progress.

The progress shows on stderr and in the page ("preparing solver…")."""

from __future__ import annotations

import logging
import sys
import threading
import time

log = logging.getLogger("cinegen.serve")


class Preparation:
    """`kinematics.prepare(progress)` in a thread started by `start()`, in parallel with the rest
    of the start-up (parsing files, starting viser); `show_in(server)` puts "preparing solver…"
    with a progress bar into the page until `wait()` returns (then the engines may start, and
    the first drag runs compiled code). A failure is logged, never raised: the engines' warm-up
    step compiles what is missing."""

    def __init__(self, stream=None):
        self.stream = stream if stream is not None else sys.stderr
        self.state = (0, 1, "starting")
        self.seconds: float | None = None
        self.error: BaseException | None = None
        self._handles: tuple | None = None
        self._lock = threading.Lock()
        self._thread = threading.Thread(target=self._run, name="cinegen-prepare", daemon=True)

    def start(self) -> "Preparation":
        self._thread.start()
        return self

    def _progress(self, done: int, total: int, label: str) -> None:
        self.state = (done, total, label)
        if done < total:
            print(f"preparing solver… {done}/{total} {label}", file=self.stream, flush=True)
        self._show()

    def _run(self) -> None:
        from ..kinematics import prepare
        t0 = time.perf_counter()
        try:
            prepare(self._progress)
        except Exception as exc:  # the engines' warm-up compiles instead
            self.error = exc
            log.warning("preparing the solver failed: %s: %s", type(exc).__name__, exc)
        self.seconds = time.perf_counter() - t0

    def _text(self) -> str:
        done, total, label = self.state
        return f"**preparing solver…** {done}/{total} · {label}"

    def _show(self) -> None:
        with self._lock:
            if self._handles is None:
                return
            md, bar = self._handles
            done, total, _ = self.state
            try:
                md.content = self._text()
                bar.value = min(100.0, 100.0 * done / max(total, 1))
            except Exception:  # a closing server: the terminal still shows the progress
                pass

    def show_in(self, server) -> None:
        """Show the progress in the page (a markdown line and a progress bar) until `wait()`."""
        with self._lock:
            if self._thread.is_alive() or self.seconds is None:
                self._handles = (server.gui.add_markdown(self._text()),
                                 server.gui.add_progress_bar(0.0, animated=True))
        self._show()

    def wait(self, timeout: float | None = None) -> float | None:
        """Block until prepared, take the page's progress down; the seconds it took (None:
        still running after `timeout`)."""
        self._thread.join(timeout)
        if self._thread.is_alive():
            return None
        with self._lock:
            handles, self._handles = self._handles, None
        for h in handles or ():
            try:
                h.remove()
            except Exception:
                pass
        if self.error is None:
            print(f"solver ready ({self.seconds:.1f} s)", file=self.stream, flush=True)
        return self.seconds
