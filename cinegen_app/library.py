"""Where the robot library is: the RAFF files (and their meshes) shipped with CINEGEN.

The library lives in the repository's top-level `robots/` folder. A wheel ships it as package data
inside the installed package (`cinegen_app/robots/`, mapped from `robots/` by pyproject.toml); a
source checkout or an editable install finds the folder next to the package.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path


def robots_dir() -> Path:
    """The folder holding the library's RAFF files: the installed copy when there is one, else the
    checkout's top-level `robots/`. FileNotFoundError (naming both places) when neither exists."""
    installed = Path(str(resources.files("cinegen_app"))) / "robots"
    if installed.is_dir():
        return installed
    checkout = Path(__file__).resolve().parent.parent / "robots"
    if checkout.is_dir():
        return checkout
    raise FileNotFoundError(f"no robot library: neither {installed} nor {checkout} exists")


def library_files() -> list[Path]:
    """The library's RAFF files, sorted by name."""
    return sorted(robots_dir().glob("*.raff"))
