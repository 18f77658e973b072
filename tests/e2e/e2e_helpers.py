"""Shared by the headless-client e2e tests (test_panda.py, test_minidelta.py); tests/e2e is on
sys.path through the `pythonpath` setting in pyproject.toml."""

from __future__ import annotations

import time

import numpy as np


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
