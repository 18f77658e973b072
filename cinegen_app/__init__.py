"""CINEGEN: a kinematic generator and teleoperation app for any robot arm.

Public API:
    load_raff(path) / parse_raff(text, source) -> Document
    load_robot(path, xacro_args=None) -> Document   (.raff, .urdf, .xacro)
    write_raff(document) -> str
    RaffError
    Kinematics(robot), Solver(kinematics), Target, KinematicsError
"""

from __future__ import annotations

from .model import Base, Document, Frame, Link, LoopConstraint, Robot, SensorConstraint, SensorSpec
from .raff.errors import RaffError

__version__ = "0.1.0"

__all__ = [
    "Base", "Document", "Frame", "Link", "LoopConstraint", "Robot", "SensorConstraint", "SensorSpec",
    "RaffError", "load_raff", "load_robot", "parse_raff", "write_raff", "Kinematics", "Solver",
    "Target", "KinematicsError",
]


def __getattr__(name: str):
    # Lazy imports keep `import cinegen_app` cheap and let each part land on its own.
    if name in ("load_raff", "parse_raff"):
        from .raff import parser
        return getattr(parser, name)
    if name == "load_robot":
        from .loading import load_robot
        return load_robot
    if name == "write_raff":
        from .raff.writer import write_raff
        return write_raff
    if name == "Kinematics":
        from .kinematics.tree import Kinematics
        return Kinematics
    if name in ("Target", "KinematicsError"):
        from . import kinematics
        return getattr(kinematics, name)
    if name == "Solver":
        from .kinematics.solver import Solver
        return Solver
    raise AttributeError(f"module 'cinegen_app' has no attribute {name!r}")
