"""Find ROS packages without ROS, and resolve URDF mesh URIs (`package://`, `file://`, relative paths).

A package NAME (xacro's `$(find NAME)`, a mesh's `package://NAME/...`) is searched, in order:

1. the `--package-path` folders (`set_package_path`), each one a package or a folder of packages,
   searched recursively as ROS does (a folder holding a `package.xml` is a package and is not
   entered; CATKIN_IGNORE and `rospack_nosubdirs` stop the search; hidden folders are skipped),
   then, without a package.xml, the folder itself when named NAME or its sub-folder NAME;
2. the `ROS_PACKAGE_PATH` entries (colon-separated), the same way;
3. each `AMENT_PREFIX_PATH` entry's `share/NAME` (ROS 2 installs);
4. up from the robot file's folder: an ancestor whose `package.xml` names NAME, an ancestor
   named NAME, an ancestor's sub-folder NAME, and, when the file lies in a package, the `src`
   folder of its workspace on the way up (searched recursively as in 1), so that the packages
   of one workspace find each other.

The recursive search is rospkg's (`rospkg.list_by_path`, the crawl behind `rospack find`).
xacrodoc (which wraps the same crawl) is not used: its package finder is one per process and
only grows (`look_in` adds paths, only `reset` removes them), it replaces xacro's `$(find)` as
soon as it is imported, searches AMENT_PREFIX_PATH only through ament_index_python (a ROS
install), and its not-found error does not say where it looked; here the order above, the
places searched (`searched_places`) and the `--package-path` of each command are kept per call.
"""

from __future__ import annotations

import os
import re
import threading
from functools import lru_cache
from pathlib import Path
from urllib.parse import unquote, urlparse

__all__ = ["resolve_uri", "find_package", "set_package_path", "package_path", "searched_places",
           "PackageNotFound"]

_PKG_NAME = re.compile(r"<name>\s*([^<\s]+)\s*</name>")

_package_path: tuple[Path, ...] = ()  # --package-path, in the order given
_crawl_lock = threading.Lock()
_crawled: dict[str, dict[str, str]] = {}  # folder -> {package name: its folder}, rospkg's crawl
_crawl_problems: dict[str, str] = {}  # folder -> why its crawl stopped early


class PackageNotFound(LookupError):
    """A ROS package that none of the search places holds (`str()`: the name and the places)."""

    def __init__(self, name: str, start: str | os.PathLike | None):
        self.name = name
        self.places = searched_places(name, start)
        super().__init__(f"package {name!r} not found (searched {self.places})")


def set_package_path(dirs) -> None:
    """The `--package-path` folders, searched before ROS_PACKAGE_PATH (for the whole process)."""
    global _package_path
    _package_path = tuple(Path(d).expanduser().absolute() for d in (dirs or ()))


def package_path() -> tuple[Path, ...]:
    """The folders given by `set_package_path` (the `--package-path` options)."""
    return _package_path


def _env_paths(var: str) -> list[Path]:
    return [Path(e) for e in os.environ.get(var, "").split(os.pathsep) if e]


@lru_cache(maxsize=256)
def _package_xml_name(folder: Path) -> str | None:
    try:
        text = (folder / "package.xml").read_text(encoding="utf-8", errors="replace")
    except OSError:
        return None
    m = _PKG_NAME.search(text)
    return m.group(1) if m else None


def _crawl(folder: Path, refresh: bool) -> dict[str, str]:
    """{package: folder} below `folder` (rospkg's crawl, cached; `refresh` crawls again)."""
    import rospkg
    from rospkg.manifest import InvalidManifest

    key = str(folder)
    with _crawl_lock:
        if refresh or key not in _crawled:
            cache: dict[str, str] = {}
            _crawl_problems.pop(key, None)
            if folder.is_dir():
                try:
                    rospkg.list_by_path(rospkg.MANIFEST_FILE, key, cache)
                except (InvalidManifest, OSError) as e:  # rospkg stops at a bad package.xml
                    _crawl_problems[key] = str(e)
            _crawled[key] = cache
        return _crawled[key]


def _in_tree(name: str, folder: Path) -> Path | None:
    for refresh in (False, True):  # a miss, or a package moved since: crawl again
        found = _crawl(folder, refresh).get(name)
        if found is not None and Path(found).is_dir():
            return Path(found)
    # as before rospkg's crawl: an entry named NAME, or its sub-folder NAME, without package.xml
    # (ROS would not take them; bare copies of description folders rely on it)
    if folder.name == name and folder.is_dir():
        return folder
    return folder / name if (folder / name).is_dir() else None


def _walk_up(name: str, start: Path) -> Path | None:
    in_package = False  # a `src` folder is searched when the robot file lies in one of its packages
    for folder in (start, *start.parents):
        own = _package_xml_name(folder)
        if own == name or folder.name == name:
            return folder
        if (folder / name).is_dir():
            return folder / name
        in_package = in_package or own is not None
        if in_package and folder.name == "src":  # the source folder of a catkin / colcon workspace
            found = _in_tree(name, folder)
            if found is not None:
                return found
    return None


def find_package(name: str, start: str | os.PathLike | None) -> Path | None:
    """The folder of ROS package `name`, or None (see the module docstring for the order);
    `start` is the robot file's folder (None: no search up from a file)."""
    for folder in (*_package_path, *_env_paths("ROS_PACKAGE_PATH")):
        found = _in_tree(name, folder)
        if found is not None:
            return found
    for prefix in _env_paths("AMENT_PREFIX_PATH"):
        if (prefix / "share" / name).is_dir():
            return prefix / "share" / name
    if start is not None:
        return _walk_up(name, Path(start).absolute())
    return None


def searched_places(name: str, start: str | os.PathLike | None) -> str:
    """Where `find_package(name, start)` looks, for error messages."""
    def listed(paths) -> str:
        out = []
        for p in paths:
            why = _crawl_problems.get(str(p))
            out.append(f"{p}" + ("" if p.is_dir() else " (no such folder)")
                       + (f" (search stopped: {why})" if why else ""))
        return ", ".join(out) if out else "(none)"

    ros = os.environ.get("ROS_PACKAGE_PATH")
    parts = [f"--package-path {listed(_package_path)}",
             "ROS_PACKAGE_PATH " + (listed(_env_paths("ROS_PACKAGE_PATH")) if ros else "(not set)")]
    ament = _env_paths("AMENT_PREFIX_PATH")
    parts.append("AMENT_PREFIX_PATH " + (", ".join(str(p / "share" / name) for p in ament)
                                         if ament else "(not set)"))
    if start is not None:
        parts.append(f"up from {Path(start).absolute()} (package.xml, folders named {name}, a workspace's src/)")
    return "; ".join(parts)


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
            return None, str(PackageNotFound(name, folder))
        return (pkg / unquote(sub)).resolve(), None
    if uri.startswith("file://"):
        parsed = urlparse(uri)
        p = Path(unquote(parsed.netloc + parsed.path))
        return (p if p.is_absolute() else (Path(folder) / p)).resolve(), None
    if re.match(r"^[A-Za-z][A-Za-z0-9+.-]+://", uri):
        return None, f"unsupported URI scheme in {uri!r}"
    p = Path(uri).expanduser()
    return (p if p.is_absolute() else (Path(folder) / p)).resolve(), None
