"""Everything CINEGEN takes from viser 1.1.1's private API, in one module: fast pose setters and the roles' gate.

viser is pinned (pyproject.toml); tests/app/test_viser_private.py fails when an upgrade moves
any of what is used here, and no other module may touch viser internals.

Fast pose setters. A viser setter (`handle.position = p`) validates its argument and compares it with the
stored value before queueing a message: tens of microseconds a call. The publisher has
already compared against what it last sent, so for a viser 1.1.1 scene handle these
functions update the handle's state in place and queue the same `SetPositionMessage` /
`SetOrientationMessage` the setter would. Any other handle (a different viser, a removed
node) goes through the public setter. `counts` says which path ran (a test checks that the
fast one is in use with the installed viser).

Roles. Everything here reaches into viser internals (checked by tests/app/test_roles.py::test_private_api_still_works, which fails when an upgrade moves them):

- `server._websock_server` (infra.WebsockServer): `_live_connections[client_id]` is the
  websockets `ServerConnection` (its `.request.path` / `.request.headers` are the upgrade
  request, so the `?token=` of the websocket URL; `.remote_address` its peer,
  `.protocol.close_sent` the close frame the server sent, `.protocol.max_message_size` the
  frame size limit); `_handle_incoming_message` is the coroutine
  every decoded client message goes through before any viser handler (GUI, gizmo, click,
  share, upload) sees it; `on_client_connect` / `on_client_disconnect` fire for every socket,
  before its messages are read.
- The per-connection `WebsockClientConnection` gets the same message (its own handlers:
  camera, client-scoped GUI); it is gated too, with the server-level verdict.
- `server.gui._gui_input_handle_from_uuid`, `server.scene._handle_from_transform_controls_name`:
  the handles a message names.
"""

from __future__ import annotations

import asyncio
import logging
import time
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any, Callable, Iterator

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


def fast_path_ok(h: viser.SceneNodeHandle) -> bool:
    """Whether `h` has the viser 1.1.1 scene-handle internals the fast path relies on."""
    impl = getattr(h, "_impl", None)
    return (impl is not None and not getattr(impl, "removed", True)
            and isinstance(getattr(impl, "position", None), np.ndarray)
            and isinstance(getattr(impl, "wxyz", None), np.ndarray)
            and callable(getattr(getattr(impl, "api", None), "_queue_scene_message", None)))


def set_position(h: viser.SceneNodeHandle, p: tuple) -> None:
    """`h.position = p` (a tuple of 3 floats, already compared with what was last sent)."""
    if _SetPosition is not None and fast_path_ok(h):
        impl = h._impl
        impl.position[:] = p
        impl.api._queue_scene_message(_SetPosition(impl.name, p))
        counts.fast += 1
    else:
        h.position = p
        counts.fallback += 1


def set_wxyz(h: viser.SceneNodeHandle, q: tuple) -> None:
    """`h.wxyz = q` (a tuple of 4 floats), the counterpart of `set_position`."""
    if _SetOrientation is not None and fast_path_ok(h):
        impl = h._impl
        impl.wxyz[:] = q
        impl.api._queue_scene_message(_SetOrientation(impl.name, q))
        counts.fast += 1
    else:
        h.wxyz = q
        counts.fallback += 1


# ---------------------------------------------------------------- roles: the gate
log = logging.getLogger("cinegen.roles")


def _ws(server: viser.ViserServer):
    return server._websock_server


def request_path(server: viser.ViserServer, client_id: int) -> str | None:
    """The websocket upgrade request's path with its query ('/?token=...'), None if gone."""
    conn = _ws(server)._live_connections.get(client_id)
    req = getattr(conn, "request", None)
    return None if req is None else req.path


def request_headers(server: viser.ViserServer, client_id: int) -> dict[str, str]:
    conn = _ws(server)._live_connections.get(client_id)
    req = getattr(conn, "request", None)
    return {} if req is None else {k: v for k, v in req.headers.raw_items()}


def gui_handle(server: viser.ViserServer, uuid: str):
    """The server GUI input handle with this uuid (None: unknown or client-scoped)."""
    return server.gui._gui_input_handle_from_uuid.get(uuid)


def handle_uuid(handle) -> str:
    """The uuid messages carry for a GUI handle."""
    return handle._impl.uuid


def gizmo_handle(server: viser.ViserServer, name: str) -> viser.TransformControlsHandle | None:
    return server.scene._handle_from_transform_controls_name.get(name)


#: Close codes the server sends for a client's fault: policy violation (the roles' gate),
#: message too big (websockets, over `Gate.max_message_bytes`).
VIOLATION_CODES = (1008, 1009)


class Penalties:
    """Per remote host: the back-off before its next connection is served after one of its
    clients was closed for a violation: 0.5 s, doubling with each further violation within
    PENALTY_MEMORY_S, up to PENALTY_MAX_S; forgotten after PENALTY_MEMORY_S without one. Clients
    behind one reverse proxy share its host: a flooder there delays (never refuses) new
    connections through it, and never touches connected ones."""

    FIRST_S = 0.5
    PENALTY_MAX_S = 16.0
    PENALTY_MEMORY_S = 60.0

    def __init__(self, clock: Callable[[], float] | None = None):
        self.clock = clock or time.monotonic
        self._hosts: dict[str, tuple[int, float]] = {}  # host -> (level, time of the last violation)
        self._locks: dict[str, asyncio.Lock] = {}

    def violation(self, host: str) -> None:
        now = self.clock()
        level, last = self._hosts.get(host, (0, -1e18))
        level = level + 1 if now - last < self.PENALTY_MEMORY_S else 1
        self._hosts[host] = (level, now)

    def delay(self, host: str) -> float:
        """Seconds a new connection from `host` waits now (0: none)."""
        entry = self._hosts.get(host)
        if entry is None:
            return 0.0
        level, last = entry
        if self.clock() - last >= self.PENALTY_MEMORY_S:
            self._hosts.pop(host, None)
            self._locks.pop(host, None)
            return 0.0
        return min(self.FIRST_S * 2.0 ** (level - 1), self.PENALTY_MAX_S)

    def lock(self, host: str) -> asyncio.Lock:
        """Penalised connections of one host pass one at a time."""
        lk = self._locks.get(host)
        if lk is None:
            lk = self._locks[host] = asyncio.Lock()
        return lk


def _remote_host(live) -> str:
    try:
        addr = live.remote_address
        return str(addr[0]) if isinstance(addr, (tuple, list)) else str(addr)
    except Exception:
        return "?"


class Gate:
    """Installs `decide(client_id, message) -> "ok" | "drop" | "close:<reason>"` in front of
    every viser message handler, and per-socket open/close callbacks."""

    def __init__(self, server: viser.ViserServer, decide: Callable[[int, Any], str],
                 on_open: Callable[[int, str | None], None], on_close: Callable[[int], None],
                 max_message_bytes: int = 64 << 10):
        self.server = server
        self.decide = decide
        self.max_message_bytes = int(max_message_bytes)
        self.connections: dict[int, Any] = {}  # client id -> infra WebsockClientConnection
        self._paused: set[int] = set()  # clients whose socket is not read for a moment
        self._slow_level: dict[int, tuple[int, float]] = {}
        self._orig_resume: dict[int, Any] = {}
        self._closing: set[int] = set()
        self._verdicts: dict[int, bool] = {}  # id(message) -> allowed (server level, for the client level)
        # client id -> (websockets connection, remote host): its close code and host at close
        self._live: dict[int, tuple[Any, str]] = {}
        self.penalties = Penalties()  # hosts whose clients were closed for a violation
        ws = _ws(server)
        self._orig = ws._handle_incoming_message

        async def gated(client_id, message) -> None:
            ok = self._check(client_id, message)
            if len(self._verdicts) > 10000:  # never popped (a message without client-level pass)
                self._verdicts.clear()
            self._verdicts[id(message)] = ok
            if ok:
                await self._orig(client_id, message)

        ws._handle_incoming_message = gated

        async def opened(conn) -> None:
            cid = conn.client_id
            live = ws._live_connections.get(cid)
            host = _remote_host(live)
            self._live[cid] = (live, host)
            delay = self.penalties.delay(host)
            if delay > 0.0:
                # a host whose client was just closed for a violation waits before its next
                # connection is served (one at a time): a reconnecting flooder costs the server a
                # scene replay per back-off period, not one per attempt
                async with self.penalties.lock(host):
                    await asyncio.sleep(self.penalties.delay(host))
            # client->server messages are small (CINEGEN has no upload button, whose 512 KiB parts
            # are the only big ones viser sends): a bigger frame closes the socket (1009) from its
            # header, before it is read or decoded
            try:
                live.protocol.max_message_size = self.max_message_bytes
            except AttributeError:
                log.warning("cannot limit the message size of client %s", cid)
            self.connections[cid] = conn
            orig_conn = conn._handle_incoming_message

            async def conn_gated(client_id, message) -> None:
                ok = self._verdicts.pop(id(message), None)
                if ok is None:  # the server-level gate has not seen it (not expected)
                    ok = self._check(client_id, message)
                if ok:
                    await orig_conn(client_id, message)

            conn._handle_incoming_message = conn_gated
            on_open(cid, request_path(server, cid))

        async def closed(conn) -> None:
            live, host = self._live.pop(conn.client_id, (None, None))
            sent = getattr(getattr(live, "protocol", None), "close_sent", None)
            if host is not None and getattr(sent, "code", None) in VIOLATION_CODES:
                self.penalties.violation(host)
            self.connections.pop(conn.client_id, None)
            self._slow_level.pop(conn.client_id, None)
            self._orig_resume.pop(conn.client_id, None)
            self._paused.discard(conn.client_id)
            on_close(conn.client_id)

        # infra level: fires per socket before its first message is read (viser's own
        # client-connect waits for a camera message)
        ws.on_client_connect(opened)
        ws.on_client_disconnect(closed)

    def _check(self, client_id: int, message) -> bool:
        try:
            v = self.decide(client_id, message)
        except Exception:
            log.exception("gate: client %s %s", client_id, type(message).__name__)
            return False
        if v == "ok":
            return True
        if v == "slow":
            self.slow_down(client_id)
        elif v.startswith("close"):
            self.disconnect(client_id, v.partition(":")[2] or "policy violation")
        return False

    def slow_down(self, client_id: int) -> None:
        """Stop reading this client's socket for a while (called in the event loop): its
        messages wait in TCP buffers and its sender blocks, costing the server nothing. What
        was already read (one chunk, up to 256 KiB) is still decoded and dropped, so the pause
        doubles (0.25 s ... 4 s) while the client keeps going over its rate. websockets'
        own flow control resumes reading when its queue drains: held off meanwhile."""
        if client_id in self._paused:
            return
        live = _ws(self.server)._live_connections.get(client_id)
        transport = getattr(live, "transport", None)
        if transport is None:
            return
        loop = asyncio.get_running_loop()
        now = loop.time()
        level, last = self._slow_level.get(client_id, (0, -1e9))
        level = min(level + 1, 5) if now - last < 5.0 else 1
        self._slow_level[client_id] = (level, now)
        orig = self._orig_resume.get(client_id)
        if orig is None:
            orig = self._orig_resume[client_id] = transport.resume_reading

            def guarded_resume() -> None:
                if client_id not in self._paused:
                    orig()

            try:
                transport.resume_reading = guarded_resume
            except AttributeError:
                pass
        try:
            transport.pause_reading()
        except Exception:
            return
        self._paused.add(client_id)

        def resume() -> None:
            self._paused.discard(client_id)
            try:
                if not transport.is_closing():
                    orig()
            except Exception:
                pass

        loop.call_later(0.25 * 2 ** (level - 1), resume)

    def disconnect(self, client_id: int, reason: str) -> None:
        """Close a client's socket (1008 policy violation); from any thread; once."""
        live = _ws(self.server)._live_connections.get(client_id)
        if live is None or client_id in self._closing:
            return
        self._closing.add(client_id)
        loop = self.server._websock_server._broadcast_buffer.event_loop

        async def close() -> None:
            try:
                await asyncio.wait_for(live.close(1008, reason[:120]), 0.5)
            except Exception:
                pass
            try:
                live.transport.abort()
            except Exception:
                pass
            self._closing.discard(client_id)

        try:
            running = asyncio.get_running_loop()
        except RuntimeError:
            running = None
        if running is loop:
            loop.create_task(close())
        else:
            asyncio.run_coroutine_threadsafe(close(), loop)

    def send(self, client_id: int, message) -> bool:
        """Queue a viser message for one client only."""
        conn = self.connections.get(client_id)
        if conn is None or client_id not in _ws(self.server)._live_connections:
            return False
        conn.queue_message(message)
        return True


def gui_disable_message(uuid: str, disabled: bool):
    from viser import _messages
    return _messages.GuiUpdateMessage(uuid, {"disabled": bool(disabled)})


def gizmo_pose_messages(name: str, position, wxyz) -> list:
    from viser import _messages
    return [_messages.SetPositionMessage(name, tuple(float(v) for v in position)),
            _messages.SetOrientationMessage(name, tuple(float(v) for v in wxyz))]


def input_uuids(server: viser.ViserServer) -> dict[str, Any]:
    """uuid -> handle of every server GUI input (buttons, sliders, dropdowns ...)."""
    return dict(server.gui._gui_input_handle_from_uuid)

# -- GUI containers (scene/panels/tabs.py) ---------------------------------------------------------
# viser 1.1.1 keeps the container new GUI elements go into per thread (`GuiApi._set_container_uuid`,
# snapshot / restore around a `with` block); a `GuiTabHandle` used as a context refuses to be
# entered twice at once (two threads building panels), and there is no public way back to the
# root from inside a folder. A tab group's tab order is the order of `_tab_handles`.

@contextmanager
def gui_container(gui: viser.GuiApi, container_id: str) -> Iterator[None]:
    """New elements of this thread go into `container_id` ("root": the top level) inside the block."""
    snapshot = gui._snapshot_container_context()
    gui._set_container_uuid(container_id)
    try:
        yield
    finally:
        gui._restore_container_context(snapshot)


def tab_container_id(tab: viser.GuiTabHandle) -> str:
    """The container id of a tab (a `GuiTabHandle`)."""
    return tab._id


def order_tabs(group: viser.GuiTabGroupHandle, key: Callable[[str], float]) -> None:
    """Sort the tabs of a tab group by `key(label)` (sent to the clients)."""
    group._tab_handles.sort(key=lambda t: key(t._label))
    group._rebuild_tab_props()


def tab_labels(group: viser.GuiTabGroupHandle) -> list[str]:
    """The labels of a tab group's tabs, in their order."""
    return list(group._tab_labels)
