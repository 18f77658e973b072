"""The robot link's safety tests of test_zenoh_loopback.py, unchanged, against `cinegen robot-sim
--jitter 0.1 --loss 0.05`: no command beyond the limits, no jump, Stop latches, lost-link
detection within the watchdog time, back without a jump."""

from __future__ import annotations

import pytest

import test_zenoh_loopback as L
from test_zenoh_loopback import test_enable_off_holds_on_reaches_then_lost_and_back_without_jump  # noqa: F401

BAD_LINK = ("--jitter", "0.1", "--loss", "0.05")


@pytest.fixture
def setup(monkeypatch):
    plain = L.robot_sim
    monkeypatch.setattr(L, "robot_sim", lambda endpoint, initial_deg, *extra: plain(endpoint, initial_deg,
                                                                                     *BAD_LINK, *extra))
    gen = L.setup.__wrapped__()
    state = next(gen)
    assert all("--jitter" in p.args and "--loss" in p.args for p in state["procs"])
    yield state
    for _ in gen:
        pass
