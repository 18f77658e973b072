"""Where the shipped data is: the robot library (RAFF, URDF, xacro files, meshes) and the web assets.

The library lives in the repository's top-level `robots/` folder, the web assets of `cinegen
publish` (the page template, the demo recording) in `static/`. A wheel ships both as package
data inside the installed package (`cinegen_app/robots/`, `cinegen_app/static/`, mapped by
setup.py); a source checkout or an editable install finds the folders next to the package.
The URDF robots of the optional `example-robot-data` package are in `cinegen_app.urdf.library`.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

#: Suffixes of the robot files the library offers.
LIBRARY_SUFFIXES = (".raff", ".urdf", ".xacro")


def _shipped(name: str) -> Path:
    """The installed copy of top-level folder `name` when there is one, else the checkout's."""
    installed = Path(str(resources.files("cinegen_app"))) / name
    if installed.is_dir():
        return installed
    checkout = Path(__file__).resolve().parent.parent / name
    if checkout.is_dir():
        return checkout
    raise FileNotFoundError(f"no {name} folder: neither {installed} nor {checkout} exists")


def robots_dir() -> Path:
    """The folder holding the library's robot files: the installed copy when there is one, else the
    checkout's top-level `robots/`. FileNotFoundError (naming both places) when neither exists."""
    return _shipped("robots")


def static_dir() -> Path:
    """The web assets (`publish/` page template, `demo/` recording): the installed copy when there
    is one, else the checkout's top-level `static/`. FileNotFoundError when neither exists."""
    return _shipped("static")


def library_files() -> list[Path]:
    """The library's robot files (`.raff`, `.urdf`, `.xacro`), sorted by name."""
    return sorted(p for p in robots_dir().iterdir() if p.is_file() and p.suffix.lower() in LIBRARY_SUFFIXES)
