"""Resolve URDF mesh URIs (`package://NAME/...`, `file://...`, relative paths) to files on disk.

`package://NAME/rest` is searched, in order: up from the URDF's folder (a folder named NAME, a
sub-folder NAME of an ancestor, or an ancestor whose package.xml names NAME), then each entry of
ROS_PACKAGE_PATH (the entry itself, ENTRY/NAME, or a package.xml naming NAME up to three levels
below), then each AMENT_PREFIX_PATH entry's share/NAME (ROS 2 installs).
"""

from __future__ import annotations

import os
import re
from functools import lru_cache
from pathlib import Path
from urllib.parse import unquote, urlparse

__all__ = ["resolve_uri", "find_package"]

_PKG_NAME = re.compile(r"<name>\s*([^<\s]+)\s*</name>")


@lru_cache(maxsize=256)
def _package_xml_name(folder: Path) -> str | None:
    try:
        text = (folder / "package.xml").read_text(encoding="utf-8", errors="replace")
    except OSError:
        return None
    m = _PKG_NAME.search(text)
    return m.group(1) if m else None


def _search_below(root: Path, name: str, depth: int) -> Path | None:
    if _package_xml_name(root) == name:
        return root
    if depth == 0:
        return None
    try:
        subs = sorted(p for p in root.iterdir() if p.is_dir() and not p.name.startswith("."))
    except OSError:
        return None
    for sub in subs:
        found = _search_below(sub, name, depth - 1)
        if found is not None:
            return found
    return None


def find_package(name: str, start: str | os.PathLike | None) -> Path | None:
    """The folder of ROS package `name`, or None (see the module docstring for the order)."""
    if start is not None:
        here = Path(start).resolve()
        for folder in (here, *here.parents):
            if folder.name == name:
                return folder
            if (folder / name).is_dir():
                return folder / name
            if _package_xml_name(folder) == name:
                return folder
    for entry in os.environ.get("ROS_PACKAGE_PATH", "").split(os.pathsep):
        if not entry:
            continue
        e = Path(entry)
        if e.name == name and e.is_dir():
            return e
        if (e / name).is_dir():
            return e / name
        found = _search_below(e, name, 3) if e.is_dir() else None
        if found is not None:
            return found
    for entry in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        if entry and (Path(entry) / "share" / name).is_dir():
            return Path(entry) / "share" / name
    return None


def resolve_uri(uri: str, folder: str | os.PathLike) -> tuple[Path | None, str | None]:
    """(path, None) for a mesh URI as written in a URDF, or (None, why) when it cannot be resolved.

    The path is returned whether or not the file exists (the caller warns when it is missing);
    None only when a `package://` package cannot be found or the scheme is unknown.
    """
    uri = uri.strip()
    if uri.startswith("package://"):
        rest = uri[len("package://"):]
        name, _, sub = rest.partition("/")
        pkg = find_package(name, folder)
        if pkg is None:
            return None, (f"package {name!r} not found (searched up from {folder}, ROS_PACKAGE_PATH "
                          "and AMENT_PREFIX_PATH)")
        return (pkg / unquote(sub)).resolve(), None
    if uri.startswith("file://"):
        parsed = urlparse(uri)
        p = Path(unquote(parsed.netloc + parsed.path))
        return (p if p.is_absolute() else (Path(folder) / p)).resolve(), None
    if re.match(r"^[A-Za-z][A-Za-z0-9+.-]+://", uri):
        return None, f"unsupported URI scheme in {uri!r}"
    p = Path(uri).expanduser()
    return (p if p.is_absolute() else (Path(folder) / p)).resolve(), None
