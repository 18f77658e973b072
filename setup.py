"""Package list for setuptools (the rest of the metadata is in pyproject.toml): the cinegen_app
packages, and the repository's top-level robots/ folder installed as cinegen_app/robots."""

from setuptools import find_packages, setup

setup(
    packages=find_packages(include=["cinegen_app", "cinegen_app.*"]) + ["cinegen_app.robots", "cinegen_app.robots.meshes"],
    package_dir={"cinegen_app.robots": "robots"},
)
