"""The wheel carries everything a user needs: built from this checkout, installed into a fresh
virtual environment outside it, run from an unrelated directory.

Truths: the repository's robots/*.raff (the library the wheel must ship, file for file), the
installed package's own location (it must be the one inside the new environment, not this
checkout), `cinegen check` accepting every shipped file, and `cinegen serve` with no file offering
exactly the shipped files in its "Robot" dropdown (read back through the headless client). The
installed copy loads the kernels this checkout compiled (one cache per version of the sources,
whatever the path: docs/kinematics.md).

Speed: the new environment has no pip and no dependencies of its own; a .pth file appends this
interpreter's site-packages (numpy, viser, numba ...) after the wheel is installed, so only
CINEGEN itself comes from the wheel.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest

from cinegen_app.client import Client
from cinegen_app.testing import ServerProcess

pytestmark = [pytest.mark.install, pytest.mark.e2e]

REPO = Path(__file__).resolve().parents[1]
SHIPPED = ("pyproject.toml", "setup.py", "README.md", "cinegen_app", "robots", "static")


def run(cmd, **kw) -> subprocess.CompletedProcess:
    p = subprocess.run([str(c) for c in cmd], capture_output=True, text=True, timeout=300, **kw)
    assert p.returncode == 0, f"`{' '.join(map(str, cmd))}` exited {p.returncode}:\n{p.stdout}\n{p.stderr}"
    return p


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """(venv, bin dir, a clean environment, a working directory outside the checkout)."""
    base = tmp_path_factory.mktemp("install")
    src = base / "src"  # a copy: building in the checkout would leave build/ and *.egg-info there
    src.mkdir()
    for name in SHIPPED:
        s = REPO / name
        if s.is_dir():
            shutil.copytree(s, src / name, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
        else:
            shutil.copy2(s, src / name)
    run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "-w", base / "dist", src])
    wheel = next((base / "dist").glob("cinegen_app-*.whl"))

    venv = base / "venv"
    run([sys.executable, "-m", "venv", "--without-pip", venv])
    vpy = venv / "bin" / "python"
    # pip of this interpreter installs into the new environment; with --no-deps it touches nothing else
    run([sys.executable, "-m", "pip", "--python", vpy, "install", "-q", "--no-deps", "--no-index", wheel])
    # Only now make the dependencies visible (before, pip would have seen this interpreter's own
    # cinegen_app install and tried to replace it).
    vsite = Path(run([vpy, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"]).stdout.strip())
    deps = {sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"]}
    (vsite / "zz_cinegen_test_deps.pth").write_text("".join(f"{d}\n" for d in sorted(deps)))

    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV")}
    env["PATH"] = f"{venv / 'bin'}{os.pathsep}{env.get('PATH', '')}"
    elsewhere = base / "elsewhere"  # no robots/ folder, not under the checkout
    elsewhere.mkdir()
    return venv, vpy, env, elsewhere


def test_the_installed_package_ships_the_library(installed):
    venv, vpy, env, elsewhere = installed
    out = run([vpy, "-c", "import cinegen_app, cinegen_app.library as L\n"
               "print(cinegen_app.__file__); print(L.robots_dir())\n"
               "print('\\n'.join(p.name for p in L.library_files()))"], cwd=elsewhere, env=env).stdout.split("\n")
    package, robots, names = Path(out[0]), Path(out[1]), [n for n in out[2:] if n]
    assert package.is_relative_to(venv) and robots.is_relative_to(venv), (package, robots)
    assert names == sorted(p.name for p in (REPO / "robots").glob("*.raff"))
    assert sorted(p.name for p in (robots / "meshes").iterdir()) == sorted(p.name for p in (REPO / "robots" / "meshes").iterdir())


def test_the_installed_package_ships_the_web_assets(installed):
    """static/ (the publish page template, the demo recording) is inside the installed package, file for file."""
    venv, vpy, env, elsewhere = installed
    static = Path(run([vpy, "-c", "from cinegen_app.library import static_dir; print(static_dir())"],
                      cwd=elsewhere, env=env).stdout.strip())
    assert static.is_relative_to(venv), static
    shipped = sorted(str(p.relative_to(REPO / "static")) for p in (REPO / "static").rglob("*") if p.is_file())
    assert sorted(str(p.relative_to(static)) for p in static.rglob("*") if p.is_file()) == shipped


def test_cinegen_check_accepts_the_installed_library(installed):
    venv, vpy, env, elsewhere = installed
    robots = Path(run([vpy, "-c", "from cinegen_app.library import robots_dir; print(robots_dir())"],
                      cwd=elsewhere, env=env).stdout.strip())
    files = sorted(robots.glob("*.raff"))
    out = run([venv / "bin" / "cinegen", "check", *files], cwd=elsewhere, env=env).stdout
    assert len(files) == len(list((REPO / "robots").glob("*.raff")))
    for f in files:
        assert f"{f}: ok" in out, out


def test_cinegen_serve_without_a_file_offers_the_installed_library(installed):
    venv, vpy, env, elsewhere = installed
    from cinegen_app.urdf.library import installed as urdf_robots

    # the library files, and example-robot-data's robots when this environment has them
    expected = sorted([p.name for p in (REPO / "robots").glob("*.raff")] + [f"{n} (URDF)" for n in urdf_robots()])
    with ServerProcess([], program=[venv / "bin" / "cinegen"], cwd=elsewhere, env=env) as srv:
        with Client.connect(srv.url) as c:
            c.wait_for_scene()
            picker = c.gui("Robot", kind="dropdown")
            assert sorted(picker.props["options"]) == expected
