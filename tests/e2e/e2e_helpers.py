"""End-to-end test helpers: a served `cinegen serve` stopped with a warning, waiting for a node to settle."""

from __future__ import annotations

import signal
import time

import numpy as np


def serving(srv, what: str):
    """Generator for a server fixture: yield the started `ServerProcess`, then stop it (SIGINT) and
    print a warning with its output when it did not exit cleanly; `what` names it in the warning."""
    try:
        yield srv
    finally:
        code = srv.stop()
        if code not in (0, -signal.SIGINT):
            print(f"warning: `{what}` exited with {code} on SIGINT:\n{srv.output}")


def settled(c, name: str, quiet: float = 0.3, timeout: float = 5.0) -> np.ndarray:
    """Wait until node `name` (a cinegen_app.client.Client scene node) has not moved for `quiet`
    seconds; return its pose."""
    deadline = time.monotonic() + timeout
    last, since = c.pose(name), time.monotonic()
    while time.monotonic() < deadline:
        time.sleep(0.05)
        now = c.pose(name)
        if np.abs(now - last).max() > 1e-7:
            last, since = now, time.monotonic()
        elif time.monotonic() - since >= quiet:
            return now
    raise AssertionError(f"{name} still moving after {timeout} s")
