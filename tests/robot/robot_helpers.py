"""Shared test helpers: the Panda's joint limits, and a checker of a recorded command stream."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from cinegen_app.kinematics import Kinematics
from cinegen_app.raff.parser import load_raff
from cinegen_app.robot.limits import joint_limits

PANDA = Path(__file__).resolve().parents[2] / "robots" / "panda.raff"


def panda():
    """(robot, kinematics, JointLimits) of robots/panda.raff."""
    doc = load_raff(PANDA)
    robot = doc.robots["panda"]
    kin = Kinematics(robot)
    return robot, kin, joint_limits(robot, kin)


def check_stream(commands, limits, rel=1e-6):
    """Every consecutive pair (stamp, position, velocity) obeys the velocity, acceleration and
    position limits measured against the stamps; returns the number of pairs checked."""
    pairs = 0
    for (t0, p0, v0), (t1, p1, v1) in zip(commands, commands[1:]):
        dt = t1 - t0
        assert dt > 0
        assert np.all(np.abs(v1) <= limits.vmax * (1 + rel)), f"velocity {v1} over {limits.vmax}"
        assert np.all(np.abs(p1 - p0) <= limits.vmax * dt * (1 + rel) + 1e-12), "position step over vmax*dt"
        assert np.all(np.abs(v1 - v0) <= limits.amax * dt * (1 + rel) + 1e-12), "velocity step over amax*dt"
        assert np.all(p1 >= limits.lower - 1e-12) and np.all(p1 <= limits.upper + 1e-12)
        pairs += 1
    return pairs
