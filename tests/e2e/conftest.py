"""Fixtures for the end-to-end tests: `cinegen serve` as a subprocess, one per robot per module.

`cinegen_app.testing.ServerProcess` picks a free port (bind 127.0.0.1:0), starts
`python -m cinegen_app.cli serve FILE --host 127.0.0.1 --port P`, waits for the URL line and a scene
with robots; teardown sends SIGINT (Ctrl-C must stop the app cleanly) and kills after a grace period.
"""

from __future__ import annotations

from pathlib import Path

import pytest

import urdf_helpers
from e2e_helpers import joint_values_from_poses, load_robot, serving

from cinegen_app.testing import ServerProcess

from cinegen_app.library import robots_dir

REPO = Path(__file__).resolve().parents[2]
ROBOTS = robots_dir()
ARTIFACTS = REPO / "test-artifacts"


def serve(name: str):
    path = ROBOTS / f"{name}.raff"
    if not path.exists():
        pytest.fail(f"robot file {path} is missing from the robot library")
    yield from serving(ServerProcess([path], cwd=REPO), f"cinegen serve {name}.raff")


@pytest.fixture(scope="module")
def panda_server():
    yield from serve("panda")


@pytest.fixture(scope="module")
def minidelta_server():
    yield from serve("minidelta")


@pytest.fixture(scope="module")
def twoarm_server():
    yield from serve("twoarm")


@pytest.fixture(scope="module")
def panda_urdf():
    """(URDF path, server) of `cinegen serve panda-urdf` (example-robot-data's Panda)."""
    yield from urdf_helpers.serve("panda")


@pytest.fixture(scope="module")
def ur5_urdf():
    """(URDF path, server) of `cinegen serve ur5-urdf` (example-robot-data's UR5)."""
    yield from urdf_helpers.serve("ur5")


@pytest.fixture(scope="session")
def artifacts() -> Path:
    ARTIFACTS.mkdir(exist_ok=True)
    return ARTIFACTS


@pytest.fixture(scope="session")
def joints_from_poses():
    return joint_values_from_poses


@pytest.fixture(scope="session")
def robot_model():
    """robot_model("panda") -> the model.Robot parsed from robots/panda.raff."""
    return load_robot
