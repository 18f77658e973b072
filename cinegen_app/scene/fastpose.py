"""Pose setters for viser scene handles, fast on viser 1.1.1: the only module using viser's private API.

A viser setter (`handle.position = p`) validates its argument and compares it with the
stored value before queueing a message: tens of microseconds a call. The publisher has
already compared against what it last sent, so for a viser 1.1.1 scene handle these
functions update the handle's state in place and queue the same `SetPositionMessage` /
`SetOrientationMessage` the setter would. Any other handle (a different viser, a removed
node) goes through the public setter. `counts` says which path ran (a test checks that the
fast one is in use with the installed viser).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import viser

_messages = getattr(viser, "_messages", None)
_SetPosition = getattr(_messages, "SetPositionMessage", None)
_SetOrientation = getattr(_messages, "SetOrientationMessage", None)


@dataclass
class PathCounts:
    """How many pose parts were sent by each path since start (or `reset`)."""

    fast: int = 0
    fallback: int = 0

    def reset(self) -> None:
        self.fast = self.fallback = 0


counts = PathCounts()


def fast_path_ok(h) -> bool:
    """Whether `h` has the viser 1.1.1 scene-handle internals the fast path relies on."""
    impl = getattr(h, "_impl", None)
    return (impl is not None and not getattr(impl, "removed", True)
            and isinstance(getattr(impl, "position", None), np.ndarray)
            and isinstance(getattr(impl, "wxyz", None), np.ndarray)
            and callable(getattr(getattr(impl, "api", None), "_queue_scene_message", None)))


def set_position(h, p: tuple) -> None:
    """`h.position = p` (a tuple of 3 floats, already compared with what was last sent)."""
    if _SetPosition is not None and fast_path_ok(h):
        impl = h._impl
        impl.position[:] = p
        impl.api._queue_scene_message(_SetPosition(impl.name, p))
        counts.fast += 1
    else:
        h.position = p
        counts.fallback += 1


def set_wxyz(h, q: tuple) -> None:
    """`h.wxyz = q` (a tuple of 4 floats), the counterpart of `set_position`."""
    if _SetOrientation is not None and fast_path_ok(h):
        impl = h._impl
        impl.wxyz[:] = q
        impl.api._queue_scene_message(_SetOrientation(impl.name, q))
        counts.fast += 1
    else:
        h.wxyz = q
        counts.fallback += 1
