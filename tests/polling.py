"""Polling helper shared by the in-process tests (tests/ is on sys.path: pyproject.toml pythonpath)."""

from __future__ import annotations

import time


def wait_until(pred, timeout: float = 10.0, what: str = "condition", interval: float = 0.01):
    """Return pred()'s first truthy value; AssertionError naming `what` after `timeout` seconds."""
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        v = pred()
        if v:
            return v
        time.sleep(interval)
    raise AssertionError(f"timed out waiting for {what}")
