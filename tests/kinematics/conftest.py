"""Fixtures: robots built directly in Python (kinfixtures.py, which also lists the library's RAFF
robots: `library_robots()`)."""

from __future__ import annotations

import kinfixtures  # tests/kinematics is on sys.path (pyproject.toml: pythonpath)
import pytest

from cinegen_app.engine.prepare import warmup
from cinegen_app.kinematics import Kinematics


@pytest.fixture(scope="session", autouse=True)
def _compiled_kernels():
    warmup()  # numba: compile or load the cache once per process


@pytest.fixture(scope="session")
def panda_kin():
    return Kinematics(kinfixtures.panda())


@pytest.fixture(scope="session")
def puma_kin():
    return Kinematics(kinfixtures.puma())


@pytest.fixture(scope="session")
def fourbar_kin():
    return Kinematics(kinfixtures.fourbar())


@pytest.fixture(scope="session")
def delta_setup():
    robot, info = kinfixtures.delta()
    return Kinematics(robot), info


@pytest.fixture(scope="session")
def stewart_setup():
    robot, info = kinfixtures.stewart()
    return Kinematics(robot), info
