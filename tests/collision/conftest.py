"""The Panda with its generated collision shapes and three obstacles, shared by the collision tests."""

from __future__ import annotations

from pathlib import Path

import pytest

from cinegen_app.collision import allowed_collision_matrix, node_shapes, pack
from cinegen_app.kinematics import Kinematics
from cinegen_app.model import Obstacle
from cinegen_app.raff.parser import load_raff

ROBOTS = Path(__file__).resolve().parents[2] / "robots"

OBSTACLES = [Obstacle(1, "box", (0.3, 0.4, 0.2), (0.5, 0.1, 0.1), (0.0, 0.0, 0.3)),
             Obstacle(2, "sphere", (0.1,), (0.3, 0.4, 0.6)),
             Obstacle(3, "capsule", (0.4, 0.05), (0.3, -0.4, 0.5), (1.0, 0.0, 0.0))]


@pytest.fixture(scope="module")
def panda():
    robot = load_raff(ROBOTS / "panda.raff").robots["panda"]
    kin = Kinematics(robot)
    shapes = node_shapes(robot)
    acm = allowed_collision_matrix(kin, shapes, samples=500)
    arrays = pack(kin, shapes, OBSTACLES, acm.checked)
    return robot, kin, shapes, acm, arrays
