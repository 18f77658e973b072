"""Shared helpers for the recording tests: a scripted session written through the Recorder."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
MINIDELTA = ROOT / "robots" / "minidelta.raff"


def scripted_session(rec, n: int = 400, t0: float = 1_700_000_000.0, dt: float = 0.002):
    """Feed n ticks of a made-up 3-joint motion; return what was sent (the independent truth)."""
    names = ["joint1", "joint11", "joint21"]
    sent = {"t": [], "q": [], "v": [], "measured": [], "events": []}
    rec.event(t0, "enable", {"by": "test"})
    sent["events"].append((t0, "enable"))
    for k in range(n):
        t = t0 + k * dt
        q = np.array([0.5 * math.sin(k * 0.01 + i) for i in range(3)])
        v = np.array([0.5 * 0.01 / dt * math.cos(k * 0.01 + i) for i in range(3)])
        rec.joints("minidelta", "commanded", t, names, q, v)
        sent["t"].append(t)
        sent["q"].append(q)
        sent["v"].append(v)
        if k % 4 == 0:
            rec.joints("minidelta", "measured", t, names, q - 0.001, v)
            sent["measured"].append(t)
        if k % 10 == 0:
            T = np.eye(4)
            T[:3, 3] = [0.01 * math.cos(k * 0.01), 0.01 * math.sin(k * 0.01), -0.2]
            rec.targets("minidelta", t, [{"node": 30, "sensor": "gizmo", "pose": T, "translation": 3, "rotation": 0}])
            rec.sensor("minidelta", "gizmo30", t, {"node": 30, "pose": T})
            rec.solver("minidelta", t, {"status": "converged", "loop_error": 1e-10, "target_error": 2e-6,
                                        "sigma_min": 0.2, "iterations": 1})
    rec.event(t0 + n * dt, "stop", {"reason": "test"})
    sent["events"].append((t0 + n * dt, "stop"))
    sent["names"] = names
    sent["t"] = np.array(sent["t"])
    sent["q"] = np.array(sent["q"])
    sent["v"] = np.array(sent["v"])
    return sent


@pytest.fixture
def minidelta_source():
    from cinegen_app.record.recorder import robot_source_from_file
    return robot_source_from_file(MINIDELTA)
