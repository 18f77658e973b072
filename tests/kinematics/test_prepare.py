"""prepare(): compile or load every kernel with progress reports; the numba cache directory rule."""

from __future__ import annotations

from pathlib import Path

import pytest

from cinegen_app.kinematics import prepare
from cinegen_app.kinematics.kernels import _cache


def test_prepare_reports_progress_in_order():
    """Truth: the progress contract: (done, total, label) from 0 to total, the last one "ready"."""
    calls = []
    seconds = prepare(lambda done, total, label: calls.append((done, total, label)))
    total = calls[0][1]
    assert [c[0] for c in calls] == list(range(total + 1))
    assert all(c[1] == total for c in calls) and calls[-1][2] == "ready"
    assert all(isinstance(c[2], str) and c[2] for c in calls)
    assert seconds >= 0.0


@pytest.fixture
def clean_env(monkeypatch, tmp_path):
    for var in ("NUMBA_CACHE_DIR", "CINEGEN_CACHE_DIR", "XDG_CACHE_HOME"):
        monkeypatch.delenv(var, raising=False)
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    return monkeypatch


def read_only_package(monkeypatch, tmp_path):
    pkg = tmp_path / "site-packages" / "kernels"
    real = _cache._writable
    monkeypatch.setattr(_cache, "PACKAGE_DIR", pkg)
    monkeypatch.setattr(_cache, "_writable", lambda p: False if Path(p).is_relative_to(pkg) else real(p))


def test_cache_dir_next_to_a_writable_package(clean_env, tmp_path):
    """Truth: the documented rule: a writable package keeps numba's default (None)."""
    clean_env.setattr(_cache, "PACKAGE_DIR", tmp_path / "pkg")
    assert _cache.choose_cache_dir() is None


def test_cache_dir_of_a_read_only_install(clean_env, tmp_path):
    """Truth: the documented rule: a read-only package caches under ~/.cache/cinegen/numba, or
    $XDG_CACHE_HOME/cinegen/numba, or $CINEGEN_CACHE_DIR; NUMBA_CACHE_DIR is left to numba."""
    read_only_package(clean_env, tmp_path)
    assert _cache.choose_cache_dir() == tmp_path / "home" / ".cache" / "cinegen" / "numba"
    clean_env.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert _cache.choose_cache_dir() == tmp_path / "xdg" / "cinegen" / "numba"
    clean_env.setenv("CINEGEN_CACHE_DIR", str(tmp_path / "mine"))
    assert _cache.choose_cache_dir() == tmp_path / "mine"
    assert (tmp_path / "mine").is_dir()
    clean_env.setenv("NUMBA_CACHE_DIR", str(tmp_path / "numba"))
    assert _cache.choose_cache_dir() is None


def test_unwritable_cache_dirs_fall_back_without_raising(clean_env, tmp_path):
    """Truth: the never-crash rule: every candidate refused gives None (compile without a cache)."""
    clean_env.setenv("CINEGEN_CACHE_DIR", str(tmp_path / "mine"))
    clean_env.setattr(_cache, "_writable", lambda p: False)
    assert _cache.choose_cache_dir() is None
