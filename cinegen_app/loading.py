"""`load_robot(path)`: any robot file (.raff, .urdf, .xacro) as a Document, chosen by its suffix."""

from __future__ import annotations

import os
from pathlib import Path

from .model import Document

__all__ = ["load_robot", "ROBOT_SUFFIXES", "parse_xacro_args"]

ROBOT_SUFFIXES = (".raff", ".urdf", ".xacro")


def parse_xacro_args(items) -> dict[str, str]:
    """`name:=value` strings (the `--xacro-arg` option) → {name: value}; ValueError on a bad one."""
    out: dict[str, str] = {}
    for item in items or ():
        name, sep, value = str(item).partition(":=")
        if not sep or not name.strip():
            raise ValueError(f"xacro argument {item!r}: expected name:=value")
        out[name.strip()] = value
    return out


def load_robot(path: str | os.PathLike, xacro_args: dict[str, str] | None = None) -> Document:
    """A RAFF, URDF or xacro file as a Document (RaffError on bad input, naming file and line).

    `.urdf` and `.xacro` go through `cinegen_app.urdf`; anything else is read as RAFF."""
    suffix = Path(path).suffix.lower()
    if suffix in (".urdf", ".xacro"):
        from .urdf.converting import load_urdf
        return load_urdf(path, xacro_args)
    from .raff.parser import load_raff
    return load_raff(path)  # xacro arguments only matter to xacro files
