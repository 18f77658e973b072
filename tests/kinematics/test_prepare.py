"""prepare(): compile or load every kernel with progress reports; the numba cache directory rule."""

from __future__ import annotations

import pytest

from cinegen_app.engine.prepare import prepare
from cinegen_app.kinematics.kernels import _cache


def test_prepare_reports_progress_in_order():
    """Truth: the progress contract: (done, total, label) from 0 to total, the last one "ready"
    (a phase another process holds shows, and the next one is tried, at the same count)."""
    calls = []
    seconds = prepare(lambda done, total, label: calls.append((done, total, label)))
    total = calls[0][1]
    done = [c[0] for c in calls]
    assert done == sorted(done) and set(done) == set(range(total + 1)) and done.count(total) == 1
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


def test_sources_hash_follows_the_collision_kernels(clean_env, tmp_path):
    """Truth: the collision kernel compiles the solver's `fk` into it, so both folders name the version."""
    import shutil
    copy = tmp_path / "collision"
    shutil.copytree(_cache.COLLISION_DIR, copy, ignore=shutil.ignore_patterns("__pycache__"))
    clean_env.setattr(_cache, "COLLISION_DIR", copy)
    before = _cache.sources_hash()
    with open(copy / "rows.py", "a") as f:
        f.write("\n# changed\n")
    assert _cache.sources_hash() != before


CACHE_PROBE = """
import json, sys
import numpy as np
import cinegen_app.kinematics.kernels.bounds as b
q = np.array([-2.0, 0.5, 3.0])
b.clip(q, np.full(3, -1.0), np.full(3, 1.0))
st = b.clip.stats
print(json.dumps({"file": b.__file__, "q": q.tolist(), "path": st.cache_path,
                  "hits": sum(st.cache_hits.values()), "misses": sum(st.cache_misses.values())}))
"""


def test_two_copies_of_the_sources_share_the_compiled_kernels(tmp_path):
    """Truth: numba's own cache counters, in two interpreters: a kernel compiled by one copy of the
    package is loaded, not compiled, by an identical copy elsewhere (a clone at another path, an
    installed wheel); the entries sit under <cache>/<sources hash>/kernels."""
    import json
    import os
    import shutil
    import subprocess
    import sys

    src = _cache.PACKAGE_DIR.parents[1]
    runs = []
    for name in ("a", "b"):
        shutil.copytree(src, tmp_path / name / "cinegen_app", ignore=shutil.ignore_patterns("__pycache__"))
        env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR", "XDG_CACHE_HOME")}
        env.update(PYTHONPATH=str(tmp_path / name), CINEGEN_CACHE_DIR=str(tmp_path / "cache"))
        out = subprocess.run([sys.executable, "-c", CACHE_PROBE], env=env, cwd=tmp_path, capture_output=True,
                             text=True, timeout=300)
        assert out.returncode == 0, out.stderr
        runs.append(json.loads(out.stdout.strip().splitlines()[-1]))
    a, b = runs
    assert a["file"].startswith(str(tmp_path / "a")) and b["file"].startswith(str(tmp_path / "b"))
    assert a["q"] == b["q"] == [-1.0, 0.5, 1.0]
    assert a["path"] == b["path"] == str(tmp_path / "cache" / _cache.sources_hash() / "kernels")
    assert (a["hits"], a["misses"]) == (0, 1)  # compiled (and saved) by the first copy
    assert (b["hits"], b["misses"]) == (1, 0)  # loaded by the second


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


def _taken_elsewhere(name: str) -> bool:
    """Whether the phase's lock is held, as another process sees it (a lock file of its own)."""
    import fcntl
    import os

    from cinegen_app.kinematics.kernels import CACHE_DIR
    fd = os.open(os.path.join(str(CACHE_DIR), f".prepare-{name}.lock"), os.O_RDWR | os.O_CREAT, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        return True
    finally:
        os.close(fd)
    return False


def test_held_phases_are_taken_until_prepared():
    """`hold` takes a phase's lock at once (another process finds it taken: it waits and loads),
    and `prepare` frees it when the phase is done, not before."""
    from cinegen_app.engine import prepare as P
    from cinegen_app.kinematics.kernels import CACHE_DIR
    if CACHE_DIR is None:
        pytest.fail("the kernels have no cache directory here: the phase locks are not used")
    assert not _taken_elsewhere("forward")
    assert P.hold(("forward",)) == ["forward"]
    try:
        assert _taken_elsewhere("forward")
        seen = []
        P.prepare(lambda done, total, label: seen.append((done, _taken_elsewhere("forward"))), phases=("forward",))
        assert seen[0] == (0, True) and seen[-1] == (1, False)  # held while it ran, free after
    finally:
        P._held.pop("forward", None)
    assert not _taken_elsewhere("forward")


def test_wait_held_reads_the_helpers_line_once():
    """`wait_held`: True once the helper printed its line (asked again: the same answer, the line
    is read once), False for a helper that exited without it (no wait for the timeout), False
    without a helper."""
    import subprocess
    import sys

    from cinegen_app.engine.prepare import end_helper, wait_held
    says = subprocess.Popen([sys.executable, "-c", "import sys, time; print('held', flush=True); time.sleep(30)"],
                            stdout=subprocess.PIPE)
    silent = subprocess.Popen([sys.executable, "-c", "pass"], stdout=subprocess.PIPE)
    try:
        assert wait_held(says, timeout=60.0)
        says.stdout.close()  # a second read would fail now (and otherwise wait for a line that never comes)
        assert wait_held(says, timeout=60.0)
        assert not wait_held(silent, timeout=60.0)
        assert not wait_held(None)
    finally:
        end_helper(says)
        end_helper(silent)
    assert says.poll() is not None
