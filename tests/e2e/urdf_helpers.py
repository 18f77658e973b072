"""Shared by the URDF robot e2e tests: example-robot-data's robots served by `cinegen serve NAME-urdf`."""

from __future__ import annotations

from e2e_helpers import serving
from missing import skip_or_fail

from cinegen_app.testing import ServerProcess


def missing_robot_data(reason: str):
    """example-robot-data is not installed: fail under CI=true (CI installs it), else skip with a
    visible warning. The one place every URDF-library test goes through."""
    from cinegen_app.urdf.library import INSTALL_HINT

    skip_or_fail(f"example-robot-data is not installed ({INSTALL_HINT}): {reason}")


def library_urdf(name: str):
    """The URDF of library robot `name`; skips loudly without example-robot-data (fails under CI=true)."""
    from cinegen_app.urdf.library import installed, urdf_path

    if name not in installed():
        missing_robot_data("URDF robot tests NOT run")
    return urdf_path(name)


def serve(name: str):
    path = library_urdf(name)
    """Generator for a fixture: (URDF path, `cinegen serve NAME-urdf` running); stopped at the end."""
    for srv in serving(ServerProcess([f"{name}-urdf"], startup=240), f"cinegen serve {name}-urdf"):
        yield path, srv
