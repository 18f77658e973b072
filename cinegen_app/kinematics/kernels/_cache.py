"""Where numba keeps the compiled kernels: a user-writable cache directory, chosen before numba compiles."""

from __future__ import annotations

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


def user_cache_dir() -> Path:
    """$CINEGEN_CACHE_DIR, else $XDG_CACHE_HOME/cinegen/numba, else ~/.cache/cinegen/numba."""
    explicit = os.environ.get("CINEGEN_CACHE_DIR")
    if explicit:
        return Path(explicit).expanduser()
    xdg = os.environ.get("XDG_CACHE_HOME")
    base = Path(xdg).expanduser() if xdg else Path.home() / ".cache"
    return base / "cinegen" / "numba"


def choose_cache_dir() -> Path | None:
    """The directory numba should cache in, or None for numba's default (next to the sources).

    Rule: NUMBA_CACHE_DIR set by the user wins (numba reads it itself); else $CINEGEN_CACHE_DIR
    when set; else the package's own __pycache__ when writable (editable checkouts); else the
    user cache directory; else a per-user folder in the system temp dir (logged).
    """
    if os.environ.get("NUMBA_CACHE_DIR"):
        return None
    if os.environ.get("CINEGEN_CACHE_DIR"):
        path = user_cache_dir()
        if _writable(path):
            return path
        log.warning("CINEGEN_CACHE_DIR=%s is not writable; trying the default locations", path)
    if _writable(PACKAGE_DIR / "__pycache__"):
        return None
    for path in (user_cache_dir(), Path(tempfile.gettempdir()) / f"cinegen-numba-{os.getuid()}"):
        if _writable(path):
            return path
    log.warning("no writable cache directory for the compiled kernels: they compile at every start")
    return None


def configure() -> Path | None:
    """Point numba at the chosen cache directory (before any kernel is decorated); returns it."""
    path = choose_cache_dir()
    if path is not None:
        os.environ["NUMBA_CACHE_DIR"] = str(path)
        try:
            from numba.core import config
            config.CACHE_DIR = str(path)
        except ImportError:  # pragma: no cover - numba is a dependency
            pass
    return path
