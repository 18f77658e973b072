"""prepare(): compile or load every kernel with progress reports; the numba cache directory rule."""

from __future__ import annotations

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


def test_cache_dir_rule(clean_env, tmp_path):
    """Truth: the documented rule: ~/.cache/cinegen/numba, $XDG_CACHE_HOME/cinegen/numba,
    $NUMBA_CACHE_DIR/cinegen, $CINEGEN_CACHE_DIR (each winning over the previous), then one
    folder per version of the kernel sources, created."""
    digest = _cache.sources_hash()
    assert _cache.choose_cache_dir() == tmp_path / "home" / ".cache" / "cinegen" / "numba" / digest
    clean_env.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert _cache.choose_cache_dir() == tmp_path / "xdg" / "cinegen" / "numba" / digest
    clean_env.setenv("NUMBA_CACHE_DIR", str(tmp_path / "numba"))
    assert _cache.choose_cache_dir() == tmp_path / "numba" / "cinegen" / digest
    clean_env.setenv("CINEGEN_CACHE_DIR", str(tmp_path / "mine"))
    assert _cache.choose_cache_dir() == tmp_path / "mine" / digest
    assert (tmp_path / "mine" / digest).is_dir()


def test_sources_hash_follows_every_kernel_file(clean_env, tmp_path):
    """Truth: a copy of the kernel sources with one callee file changed hashes differently (numba
    alone would keep the callers' stale cache)."""
    import shutil
    copy = tmp_path / "kernels"
    shutil.copytree(_cache.PACKAGE_DIR, copy, ignore=shutil.ignore_patterns("__pycache__"))
    clean_env.setattr(_cache, "PACKAGE_DIR", copy)
    before = _cache.sources_hash()
    assert before == _cache.sources_hash()
    with open(copy / "rows.py", "a") as f:
        f.write("\n# changed\n")
    assert _cache.sources_hash() != before


def test_unwritable_cache_dirs_fall_back_without_raising(clean_env, tmp_path):
    """Truth: the never-crash rule: an unwritable base falls back to the temp dir; every candidate
    refused gives None (compile without a cache)."""
    clean_env.setenv("CINEGEN_CACHE_DIR", str(tmp_path / "mine"))
    real = _cache._writable
    clean_env.setattr(_cache, "_writable", lambda p: False if str(p).startswith(str(tmp_path / "mine")) else real(p))
    chosen = _cache.choose_cache_dir()
    assert chosen is not None and not str(chosen).startswith(str(tmp_path / "mine"))
    assert chosen.name == _cache.sources_hash()
    clean_env.setattr(_cache, "_writable", lambda p: False)
    assert _cache.choose_cache_dir() is None
