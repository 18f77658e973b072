"""Where numba keeps the compiled kernels: a user-writable directory per version of the kernel sources,
shared by every copy of those sources (a clone elsewhere, an installed wheel)."""

from __future__ import annotations

import hashlib
import logging
import os
import tempfile
from pathlib import Path

log = logging.getLogger(__name__)

PACKAGE_DIR = Path(__file__).resolve().parent
#: the other folder of numba kernels: collision avoidance (its kernel calls the solver's `fk`)
COLLISION_DIR = PACKAGE_DIR.parents[1] / "collision"


def kernel_dirs() -> tuple[Path, ...]:
    """The folders whose numba functions are cached here (and whose sources name the version)."""
    return (PACKAGE_DIR, COLLISION_DIR)


def _writable(path: Path) -> bool:
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError:
        return False
    return os.access(path, os.W_OK | os.X_OK)


def sources_hash() -> str:
    """16 hex digits over every source file of the kernel folders (`kernel_dirs`) and the numba version.

    numba's own cache checks only the file that defines a function, not the files of the kernels
    it calls (compiled into it): a changed `rows.py` would leave a stale `step.py` kernel. One
    directory per version of all the sources avoids that.
    """
    h = hashlib.sha256()
    for folder in kernel_dirs():
        for path in sorted(folder.glob("*.py")):
            h.update(f"{folder.name}/{path.name}".encode())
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


def _numba_version() -> tuple[int, ...]:
    import numba
    return tuple(int(p) for p in numba.__version__.split(".")[:2] if p.isdigit())


def _shared_locator():
    """The locator class that files the kernels under CACHE_DIR/<their folder's name>, or None.

    numba's own user-directory locator files a function under a hash of its source folder's
    absolute path, so a second copy of the very same sources (the repository cloned elsewhere, the
    package installed from a wheel) compiled everything again: about 100 s on two cores. The
    directory already names the sources' version (`sources_hash`), and numba (0.68 on) checks a
    cached function against a hash of its file's content, not its path or time, so every copy can
    share the entries. Written here because numba's locators all key on the path; it only takes
    the files of the kernel folders (`kernel_dirs`), numba's locators keep every other function.
    """
    try:
        if _numba_version() < (0, 68):
            return None  # before 0.68 numba stamped a file by its mtime: copies would not match
        from numba.core import caching, config
    except (ImportError, ValueError):  # pragma: no cover - numba is a dependency
        return None

    class SharedLocator(caching.UserProvidedCacheLocator):
        """numba's user-directory locator without the source folder's absolute path."""

        def __init__(self, py_func, py_file):
            super().__init__(py_func, py_file)
            self._cache_path = os.path.join(config.CACHE_DIR, os.path.basename(os.path.dirname(py_file)))

        @classmethod
        def from_function(cls, py_func, py_file):
            if not config.CACHE_DIR or Path(py_file).resolve().parent not in kernel_dirs():
                return None
            return super().from_function(py_func, py_file)

    return SharedLocator


#: the locator in use (set by `configure`), found by numba through its dotted name
SharedLocator = None


def configure() -> Path | None:
    """Point numba at the chosen cache directory (before any kernel is decorated), the kernels'
    files through `SharedLocator` first; returns the directory. Sets numba's configuration only,
    not the environment (a child process chooses for itself)."""
    global SharedLocator
    path = choose_cache_dir()
    if path is None:
        return None
    try:
        from numba.core import caching, config
    except ImportError:  # pragma: no cover - numba is a dependency
        return path
    config.CACHE_DIR = str(path)
    locator = _shared_locator()
    if locator is not None and hasattr(config, "CACHE_LOCATOR_CLASSES"):
        SharedLocator = locator
        ours = f"{__name__}.SharedLocator"
        rest = config.CACHE_LOCATOR_CLASSES or ",".join(
            f"{c.__module__}.{c.__qualname__}" for c in getattr(caching.CacheImpl, "_locator_classes", ()))
        if rest and ours not in rest.split(","):  # (never ours alone: numba's would be lost)
            config.CACHE_LOCATOR_CLASSES = f"{ours},{rest}"
    return path
