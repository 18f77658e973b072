"""Shared helpers for the URDF tests: example-robot-data lookup (skips loudly, fails under CI) and FK by name."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from cinegen_app.kinematics.tree import Kinematics
from cinegen_app.urdf.converting import node_names
from cinegen_app.urdf.library import robots_dir
from urdf_helpers import missing_robot_data

DATA = Path(__file__).parent / "data"


def need_robots() -> Path:
    """example-robot-data's robots/ folder; skip (with a visible warning) or, under CI=true, fail."""
    root = robots_dir()
    if root is None:
        missing_robot_data("the real-robot URDF tests NOT run")
    return root


@pytest.fixture
def erd() -> Path:
    return need_robots()


def write(tmp_path: Path, text: str, name: str = "robot.urdf") -> Path:
    p = tmp_path / name
    p.write_text(text, encoding="utf-8")
    return p


def random_q(robot, kin: Kinematics, rng) -> np.ndarray:
    """A random configuration within limits (+-pi where unlimited), mimic joints following their master."""
    q = np.zeros(kin.n)
    for c, jid in enumerate(kin.joints):
        link = robot.links[jid]
        lo, hi = link.limits if link.limits is not None else ((-np.pi, np.pi) if link.joint == "revolute" else (-1, 1))
        q[c] = rng.uniform(lo, hi)
    for c, jid in enumerate(kin.joints):
        m = robot.links[jid].mimic
        if m is not None:
            q[c] = m.multiplier * q[kin.joint_index[m.master]] + m.offset
    return q


def poses_by_name(robot, kin: Kinematics, q) -> dict[str, np.ndarray]:
    P = kin.forward(q)
    return {name: P[nid] for name, nid in node_names(robot).items()}


def joint_values(robot, kin: Kinematics, q) -> dict[str, float]:
    return {robot.links[jid].joint_name: float(q[c]) for c, jid in enumerate(kin.joints)}
