"""The display-rate pose publisher: one thread sending the scene nodes that moved, batched.

`Publisher` waits on the `changed` event (set by the engines when q changes), then calls
every source once inside `server.atomic()` and flushes: at most `DISPLAY_RATE_HZ` batches a
second, at once after an idle period. A source is any callable returning how many nodes it
set; the live robots are sources, and a later feature (a measured-robot ghost, a replay)
adds its own with `add_source`. `NodePoses` (a fixed set of nodes, one vectorised
comparison) and `PoseMemo` (single handles such as gizmos) send only what moved.
"""

from __future__ import annotations

import logging
import threading
import time
from typing import Any, Callable

import numpy as np
import viser

from ...rotations import matrix_to_quat_wxyz, quats_wxyz
from .. import viser_private as fastpose

log = logging.getLogger(__name__)

#: Pose batches a second at most, of motion that answers no new operator input.
DISPLAY_RATE_HZ = 60.0
#: The answer to an operator's input (a drag update, a device reading) is sent at once, but
#: never sooner than this after the previous batch (s): input rates are ~20-60 Hz.
URGENT_MIN_DT = 1.0 / 250.0
#: A published pose is re-sent only when it moved by more than this (m; quaternion components).
POSE_EPS = 1e-7

#: A publisher source: queues pose updates (inside atomic()), returns how many nodes it set.
Source = Callable[[], int]


def _moved(dp: np.ndarray, dq: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    # (NaN compares False: a non-finite pose is sent)
    return ~(dp <= POSE_EPS), ~(dq <= POSE_EPS)


class NodePoses:
    """The last published poses of a fixed set of nodes, compared in one vectorised pass
    (a viser setter costs tens of microseconds: only nodes that moved are set, and only the
    part of the pose that moved; their children follow)."""

    def __init__(self) -> None:
        self.ids: list[int] = []
        self.names: list[str] = []
        self.handles: list[viser.SceneNodeHandle] = []
        self.p = np.zeros((0, 3))
        self.q = np.zeros((0, 4))
        self._row: dict[int, int] = {}
        self._now: tuple[Any, list[int], np.ndarray] | None = None  # (poses, rows, Q) of the last call

    def track(self, nodes: dict[int, tuple[str, viser.SceneNodeHandle]], poses: dict[int, np.ndarray]) -> None:
        """Follow {node: (scene name, handle)}, each last published at `poses[node]`."""
        self.ids = list(nodes)
        self.names = [nodes[n][0] for n in self.ids]
        self.handles = [nodes[n][1] for n in self.ids]
        self._row = {nid: i for i, nid in enumerate(self.ids)}
        self._now = None
        k = len(self.ids)
        self.p = np.full((k, 3), np.nan)
        self.q = np.full((k, 4), np.nan)
        for i, nid in enumerate(self.ids):
            T = poses.get(nid)
            if T is not None:
                self.p[i] = T[:3, 3]
                self.q[i] = matrix_to_quat_wxyz(T[:3, :3])

    def publish(self, poses: dict[int, np.ndarray]) -> int:
        """Set the nodes whose pose in `poses` moved; returns how many were set."""
        ids = self.ids
        if not ids:
            return 0
        try:
            T = np.stack([poses[nid] for nid in ids])
        except KeyError:  # a node without a pose (not expected): only those that have one
            idx = [i for i, nid in enumerate(ids) if nid in poses]
            if not idx:
                return 0
            T = np.stack([poses[ids[i]] for i in idx])
        else:
            idx = None
        P = np.ascontiguousarray(T[:, :3, 3], dtype=float)
        Q = quats_wxyz(T[:, :3, :3])
        self._now = (poses, idx, Q)
        last_p = self.p if idx is None else self.p[idx]
        last_q = self.q if idx is None else self.q[idx]
        dp = np.abs(P - last_p).max(axis=1)
        dq = np.minimum(np.abs(Q - last_q).max(axis=1), np.abs(Q + last_q).max(axis=1))
        move_p, move_q = _moved(dp, dq)
        moved = np.flatnonzero(move_p | move_q)
        if moved.size == 0:
            return 0
        pl, ql = P.tolist(), Q.tolist()
        rows = list(range(len(ids))) if idx is None else idx
        for k in moved.tolist():
            h = self.handles[rows[k]]
            if move_p[k]:
                fastpose.set_position(h, tuple(pl[k]))
            if move_q[k]:
                fastpose.set_wxyz(h, tuple(ql[k]))
        # only what was sent becomes the reference (a part left unsent cannot drift away)
        sel = np.asarray(rows)
        self.p[sel[move_p]] = P[move_p]
        self.q[sel[move_q]] = Q[move_q]
        return int(moved.size)


    def quat(self, poses: dict[int, np.ndarray], nid: int) -> np.ndarray:
        """The quaternion of `poses[nid]`, from the last `publish(poses)` when it computed it
        (one batch conversion serves the nodes and the gizmos on them)."""
        now = self._now
        if now is not None and now[0] is poses:
            i = self._row.get(nid)
            if i is not None:
                if now[1] is None:
                    return now[2][i]
                if i in now[1]:
                    return now[2][now[1].index(i)]
        return matrix_to_quat_wxyz(poses[nid][:3, :3])


class PoseMemo:
    """Last published poses of single handles by scene name (gizmos)."""

    def __init__(self) -> None:
        self.sent: dict[str, tuple[np.ndarray, np.ndarray]] = {}

    def remember(self, name: str, T: np.ndarray) -> None:
        self.sent[name] = (np.asarray(T[:3, 3], dtype=float).copy(), matrix_to_quat_wxyz(T[:3, :3]))

    def forget(self, name: str) -> None:
        """The next `set_pose` of `name` sends (a released gizmo snaps onto its link)."""
        self.sent.pop(name, None)

    def set_pose(self, name: str, h, T: np.ndarray, q: np.ndarray | None = None) -> int:
        """Set `h` to `T` (its quaternion `q` when known) unless that is what was last sent;
        1 when set, else 0."""
        p = np.asarray(T[:3, 3], dtype=float)
        q = matrix_to_quat_wxyz(T[:3, :3]) if q is None else np.asarray(q, dtype=float)
        last = self.sent.get(name)
        if last is not None:
            dp = float(np.abs(last[0] - p).max())
            dq = min(float(np.abs(last[1] - q).max()), float(np.abs(last[1] + q).max()))
            if dp <= POSE_EPS and dq <= POSE_EPS:
                return 0
        self.sent[name] = (p, q)
        h.position = tuple(float(v) for v in p)
        h.wxyz = tuple(float(v) for v in q)
        return 1


class Publisher:
    """The publisher thread: `publish_once` when `changed` is set, at display rate."""

    def __init__(self, server: viser.ViserServer, changed: threading.Event, stop: threading.Event,
                 lock: threading.RLock, sources: Callable[[], list[Source]],
                 urgent: threading.Event | None = None):
        self.server = server
        self.changed = changed
        self.urgent = urgent if urgent is not None else threading.Event()  # set with changed: at once
        self.stop = stop
        self.lock = lock  # held while publishing (the scene is not rebuilt meanwhile)
        self.sources = sources  # the current sources (the live robots), asked every batch
        self.extra: list[Source] = []  # added by add_source
        self.batches = 0  # batches that sent something

    def add_source(self, source: Source) -> None:
        """Call `source()` in every batch (after the robots), inside `server.atomic()`."""
        self.extra.append(source)

    def remove_source(self, source: Source) -> None:
        if source in self.extra:
            self.extra.remove(source)

    def publish_once(self) -> int:
        """One batch of the poses that moved, then flush; returns how many nodes were set
        (0: nothing was queued, no flush)."""
        n = 0
        with self.lock:
            sources = list(self.sources()) + list(self.extra)
            with self.server.atomic():
                for src in sources:
                    n += src()
        if n:
            self.server.flush()
            self.batches += 1
        return n

    def run(self) -> None:
        """Publish when q changed: at once when the last publish is more than a display period
        old (a drag update after an idle period) or when the change answers an operator's
        input (`urgent`: the operator's round trip never waits for a display period), else at
        the end of that period (continuous motion: at most DISPLAY_RATE_HZ batches a second).
        After an urgent batch the next plain one waits two periods, so that during a drag the
        batches follow the operator's inputs instead of adding frames between them. Nothing
        else runs in this thread, so a GUI refresh never delays a pose. Only batches that sent
        something count toward the rate (the engine's last converging steps move q by less
        than POSE_EPS: they must not push the next real update to the end of a display period)."""
        min_dt = 1.0 / DISPLAY_RATE_HZ
        last = -1e9
        gap = min_dt  # before the next plain batch
        while not self.stop.is_set():
            if not self.changed.wait(0.1):
                continue
            if self.stop.is_set():
                break
            wait = last + gap - time.monotonic()
            if wait > 0 and not self.urgent.is_set():
                self.urgent.wait(wait)  # cut short by an operator's input
            urgent = self.urgent.is_set()
            if urgent:
                wait = last + URGENT_MIN_DT - time.monotonic()
                if wait > 0:
                    self.stop.wait(wait)
                self.urgent.clear()
            self.changed.clear()
            t = time.monotonic()
            try:
                if self.publish_once():
                    last = t  # an empty batch sends nothing: no slot used
                    gap = 2.0 * min_dt if urgent else min_dt
            except Exception:
                last = t
                log.exception("publisher")
