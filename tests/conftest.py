"""Test-suite root. The helper modules (truth.py, polling.py and the per-directory ones) are put on
sys.path by the `pythonpath` setting in pyproject.toml, so any test can `import truth`."""

from __future__ import annotations

import pytest


def pytest_collection_modifyitems(config, items):
    """How `make test`'s two workers share the files (pytest-xdist `--dist loadgroup`).

    Each file is one unit of work (its module fixtures and its tests' order stay together), except
    that every file with browser tests joins one unit: those run one after the other on one worker
    (two software-WebGL Chromiums at once starve each other), while the other worker takes the rest.
    The longest units go first: the browser files, then the files starting `cinegen serve`
    subprocesses, then the rest; the workers take units in this order as they finish one
    (`--no-loadscope-reorder`). Within a file the order is unchanged (a stable sort), and every
    worker collects the same order."""
    def files(marker: str) -> set:
        return {item.path for item in items if item.get_closest_marker(marker) is not None}
    browser, e2e = files("browser"), files("e2e")
    items.sort(key=lambda item: 0 if item.path in browser else 1 if item.path in e2e else 2)
    for item in items:
        item.add_marker(pytest.mark.xdist_group("browser" if item.path in browser else str(item.path)))
