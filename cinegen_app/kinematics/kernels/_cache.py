"""Where numba keeps the compiled kernels: a user-writable directory per version of the kernel sources."""

from __future__ import annotations

import hashlib
import logging
import os
import tempfile
from pathlib import Path

log = logging.getLogger(__name__)

PACKAGE_DIR = Path(__file__).resolve().parent


def _writable(path: Path) -> bool:
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError:
        return False
    return os.access(path, os.W_OK | os.X_OK)


def sources_hash() -> str:
    """16 hex digits over every kernel source file and the numba version.

    numba's own cache checks only the file that defines a function, not the files of the kernels
    it calls (compiled into it): a changed `rows.py` would leave a stale `step.py` kernel. One
    directory per version of all the sources avoids that.
    """
    h = hashlib.sha256()
    for path in sorted(PACKAGE_DIR.glob("*.py")):
        h.update(path.name.encode())
        h.update(path.read_bytes())
    try:
        import numba
        h.update(numba.__version__.encode())
    except ImportError:  # pragma: no cover - numba is a dependency
        pass
    return h.hexdigest()[:16]


def base_dir() -> Path:
    """$CINEGEN_CACHE_DIR, else $NUMBA_CACHE_DIR/cinegen, else $XDG_CACHE_HOME/cinegen/numba,
    else ~/.cache/cinegen/numba."""
    explicit = os.environ.get("CINEGEN_CACHE_DIR")
    if explicit:
        return Path(explicit).expanduser()
    numba_dir = os.environ.get("NUMBA_CACHE_DIR")
    if numba_dir:
        return Path(numba_dir).expanduser() / "cinegen"
    xdg = os.environ.get("XDG_CACHE_HOME")
    base = Path(xdg).expanduser() if xdg else Path.home() / ".cache"
    return base / "cinegen" / "numba"


def choose_cache_dir() -> Path | None:
    """base_dir()/<sources_hash()>, else <system temp>/cinegen-numba-<uid>/<hash> (logged), else None
    (nothing writable: the kernels compile at every start, logged)."""
    digest = sources_hash()
    first = base_dir() / digest
    for path in (first, Path(tempfile.gettempdir()) / f"cinegen-numba-{os.getuid()}" / digest):
        if _writable(path):
            if path != first:
                log.warning("cache directory %s is not writable; caching the kernels in %s", first, path)
            return path
    log.warning("no writable cache directory for the compiled kernels: they compile at every start")
    return None


def configure() -> Path | None:
    """Point numba at the chosen cache directory (before any kernel is decorated); returns it.
    Sets numba's configuration only, not the environment (a child process chooses for itself)."""
    path = choose_cache_dir()
    if path is not None:
        try:
            from numba.core import config
            config.CACHE_DIR = str(path)
        except ImportError:  # pragma: no cover - numba is a dependency
            pass
    return path
