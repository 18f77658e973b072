"""Library robots from URDF packages installed offline (the `example-robot-data` wheel: Panda, UR5...).

    robots_dir()          # example-robot-data's robots/ folder, or None when not installed
    urdf_path("panda")    # the Panda's URDF (FileNotFoundError saying how to install it)
    load_library_robot("panda")   # its Document, with a gizmo on the tool frame ready to drag
    library_name("panda-urdf")    # "panda": a `cinegen serve` argument naming a library robot
    installed()                   # the names whose URDF is installed (["panda", "ur10", ...])
    label("panda")                # "panda (URDF)": its entry in the app's "Robot" dropdown

Command line: `python -m cinegen_app.urdf.library panda` prints the URDF path (exit 1 with the
install hint when the package is missing), for `make run ROBOT=panda-urdf`.
"""

from __future__ import annotations

import os
import sys
from importlib import metadata
from pathlib import Path

from ..model import Document, SensorConstraint, SensorSpec

__all__ = ["LIBRARY", "robots_dir", "urdf_path", "load_library_robot", "library_name", "installed",
           "label", "INSTALL_HINT"]

#: name -> (URDF path inside example-robot-data's robots/, the link a gizmo drives)
LIBRARY: dict[str, tuple[str, str]] = {
    "panda": ("panda_description/urdf/panda.urdf", "panda_hand_tcp"),
    "ur5": ("ur_description/urdf/ur5_robot.urdf", "tool0"),
    "ur3": ("ur_description/urdf/ur3_robot.urdf", "tool0"),
    "ur10": ("ur_description/urdf/ur10_robot.urdf", "tool0"),
}

INSTALL_HINT = "pip install 'cinegen_app[robots]' (the example-robot-data wheel, about 130 MB)"


def robots_dir() -> Path | None:
    """The robots/ folder of example-robot-data (env EXAMPLE_ROBOT_DATA_ROBOTS overrides), or None."""
    env = os.environ.get("EXAMPLE_ROBOT_DATA_ROBOTS")
    if env:
        return Path(env) if Path(env).is_dir() else None
    try:
        dist = metadata.distribution("example-robot-data")
    except metadata.PackageNotFoundError:
        return None
    p = Path(str(dist.locate_file("cmeel.prefix/share/example-robot-data/robots")))
    return p if p.is_dir() else None


def urdf_path(name: str) -> Path:
    """The URDF of library robot `name` (KeyError for an unknown name, FileNotFoundError if not installed)."""
    name = name.removesuffix("-urdf")
    if name not in LIBRARY:
        raise KeyError(f"no library robot {name!r} (known: {', '.join(LIBRARY)})")
    root = robots_dir()
    if root is None:
        raise FileNotFoundError(f"library robot {name!r} needs example-robot-data: {INSTALL_HINT}")
    path = root / LIBRARY[name][0]
    if not path.is_file():
        raise FileNotFoundError(f"{path} is missing from example-robot-data")
    return path


def library_name(arg: str) -> str | None:
    """The library name an argument like `panda-urdf` (or `panda`) names, else None."""
    name = str(arg).removesuffix("-urdf")
    return name if name in LIBRARY else None


def installed() -> list[str]:
    """The library robots whose URDF is installed, sorted ([] without example-robot-data)."""
    root = robots_dir()
    if root is None:
        return []
    return sorted(n for n, (rel, _) in LIBRARY.items() if (root / rel).is_file())


def label(name: str) -> str:
    """The dropdown entry of library robot `name`."""
    return f"{name.removesuffix('-urdf')} (URDF)"


def load_library_robot(name: str) -> Document:
    """The library robot as a Document, its tool link given a gizmo (sensor 1) to drag it by."""
    from .converting import load_urdf, node_names

    doc = load_urdf(urdf_path(name))
    robot = next(iter(doc.robots.values()))
    tool = node_names(robot).get(LIBRARY[name.removesuffix("-urdf")][1])
    if tool is not None:
        doc.sensors[1] = SensorSpec(id=1, device="gizmo")
        robot.sensor_constraints.append(SensorConstraint(node=tool, sensors=(0, 1)))
    return doc


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) != 1:
        print(f"usage: python -m cinegen_app.urdf.library NAME   ({', '.join(LIBRARY)})", file=sys.stderr)
        return 2
    try:
        print(urdf_path(argv[0]))
    except (KeyError, FileNotFoundError) as e:
        print(f"error: {e.args[0]}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
