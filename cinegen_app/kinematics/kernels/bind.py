"""Bind a kernel to one set of argument types: its compiled entry point, without numba's per-call dispatch."""

from __future__ import annotations

from . import plain


def bind(kernel, *args):
    """Run `kernel(*args)` once through numba's dispatcher (compiling or loading it) and return the
    compiled entry point for exactly these argument types.

    numba's dispatcher computes the type of every argument at every call; for named tuples of
    arrays this costs several microseconds (most of a solver step). The entry point skips it, so
    the caller must pass arguments of the same types every time (same dtypes, dimensions,
    C-contiguous, writable arrays; the same named-tuple classes). Array shapes are not part of
    the type: one entry point serves every robot and target layout. Falls back to the
    dispatcher itself when numba is missing or does not expose the entry point.
    """
    kernel(*args)
    try:
        sig = tuple(kernel.typeof_pyval(a) for a in args)
        return kernel.overloads[sig].entry_point
    except (AttributeError, KeyError):  # pragma: no cover - plain Python or another numba layout
        return kernel


_BOUND: dict = {}


def call_bound(kernel, *args):
    """`kernel(*args)` through the entry point bound on the first call (see `bind`): for callers
    that build every argument with the same types (the `Solver`). The plain-Python twin while the
    kernel's group compiles in the background (`plain.defer`)."""
    if plain.use_plain(kernel, args):
        plain.plain(kernel)(*args)
        return
    entry = _BOUND.get(kernel)
    if entry is None:
        _BOUND[kernel] = bind(kernel, *args)
    else:
        entry(*args)
