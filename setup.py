"""Package list for setuptools (the rest of the metadata is in pyproject.toml): the cinegen_app
packages, and the repository's top-level robots/ and static/ folders installed as
cinegen_app/robots and cinegen_app/static (cinegen_app/library.py finds them)."""

from setuptools import find_packages, setup
from setuptools.command.build_py import build_py

ROBOTS = ["cinegen_app.robots", "cinegen_app.robots.meshes", "cinegen_app.robots.tasks"]
STATIC = ["cinegen_app.static", "cinegen_app.static.publish", "cinegen_app.static.demo"]


class BuildWithStatic(build_py):
    """build_py that also ships every file of static/ (pyproject's package-data table, which
    replaces setup()'s own package_data, lists only the robot library)."""

    def finalize_options(self) -> None:
        data = self.distribution.package_data
        for pkg in STATIC[1:]:
            data.setdefault(pkg, []).append("*")
        super().finalize_options()


setup(
    packages=find_packages(include=["cinegen_app", "cinegen_app.*"]) + ROBOTS + STATIC,
    package_dir={"cinegen_app.robots": "robots", "cinegen_app.static": "static"},
    cmdclass={"build_py": BuildWithStatic},
)
