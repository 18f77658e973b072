"""Headless websocket client for a running CINEGEN (viser) server.

It speaks viser's wire protocol directly (no browser, no viser import): the
``viser-v<version>`` subprotocol, zstd-compressed msgpack frames from the
server, plain msgpack frames to it. It keeps a mirror of the scene (node poses
and properties) and of the GUI (components, labels, values), and can drive the
app as a browser would: drag gizmos, press buttons, move sliders.

    from cinegen_app.client import Client
    with Client.connect("http://127.0.0.1:8080") as c:
        c.wait_for_scene()
        robot = c.robots()[0]
        flange = c.gizmos(robot)[-1]
        start = c.pose(f"/robots/{robot}/gizmos/{flange}")
        ...

See docs/client.md for the whole API. Pure Python + numpy + websockets +
msgpack + zstandard; usable from scripts, demos and tests.
"""

from __future__ import annotations

import importlib.metadata
import math
import re
import threading
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Iterable, Sequence
from urllib.parse import unquote, urlsplit, urlunsplit

import msgpack
import numpy as np
import zstandard

from .sensors.gizmo import matrix_to_quat_wxyz, quat_wxyz_to_matrix

__all__ = [
    "Client",
    "ClientError",
    "ClientTimeout",
    "Node",
    "GuiComponent",
    "ServerProcess",
    "free_port",
    "pose_matrix",
    "matrix_to_pose",
]


class ClientError(RuntimeError):
    """Anything that goes wrong talking to the server (refused, closed, mismatched, ambiguous label ...)."""


class ClientTimeout(ClientError, TimeoutError):
    """A wait (connect, wait_for, wait_for_scene) ran out of time."""


def _default_viser_version() -> str:
    try:
        return importlib.metadata.version("viser")
    except importlib.metadata.PackageNotFoundError:  # pragma: no cover - viser is a dependency
        return "1.1.1"


# --------------------------------------------------------------------- poses


def quat_to_matrix(wxyz: Sequence[float]) -> np.ndarray:
    """3x3 rotation of a (w, x, y, z) quaternion (normalised first; zero -> identity)."""
    q = np.asarray([float(v) for v in wxyz])
    n = math.sqrt(float(q @ q))
    if not n > 0.0 or not math.isfinite(n):
        return np.eye(3)
    return quat_wxyz_to_matrix(q / n)


def matrix_to_quat(r: np.ndarray) -> np.ndarray:
    """(w, x, y, z) of a 3x3 rotation matrix (w >= 0)."""
    return matrix_to_quat_wxyz(r)


def pose_matrix(position: Sequence[float], wxyz: Sequence[float] = (1.0, 0.0, 0.0, 0.0)) -> np.ndarray:
    """4x4 homogeneous transform from a position and a (w, x, y, z) quaternion."""
    t = np.eye(4)
    t[:3, :3] = quat_to_matrix(wxyz)
    t[:3, 3] = np.asarray(position, dtype=float)
    return t


def matrix_to_pose(t: np.ndarray) -> tuple[tuple[float, float, float], tuple[float, float, float, float]]:
    """(position, wxyz) of a 4x4 transform."""
    t = np.asarray(t, dtype=float)
    q = matrix_to_quat(t[:3, :3])
    return (float(t[0, 3]), float(t[1, 3]), float(t[2, 3])), (float(q[0]), float(q[1]), float(q[2]), float(q[3]))


def _as_pose(p: Any, current: np.ndarray) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """Accept a 4x4, a (position, wxyz) pair, or a bare 3-vector (keeps the current orientation)."""
    if isinstance(p, tuple) and len(p) == 2 and np.size(p[0]) == 3 and np.size(p[1]) == 4:
        return tuple(float(v) for v in p[0]), tuple(float(v) for v in p[1])
    a = np.asarray(p, dtype=float)
    if a.shape == (4, 4):
        return matrix_to_pose(a)
    if a.shape == (3,):
        t = current.copy()
        t[:3, 3] = a
        return matrix_to_pose(t)
    raise ValueError(f"a pose is a 4x4 matrix, a (position, wxyz) pair or a 3-vector, not {a.shape}")


# --------------------------------------------------------------------- state


@dataclass
class Node:
    """One scene node variant as the server described it."""

    name: str
    type: str | None  # message class name (FrameMessage, MeshMessage, TransformControlsMessage ...), None if only a pose arrived
    owner: str = ""
    virtual: bool = False
    props: dict = field(default_factory=dict)
    position: np.ndarray = field(default_factory=lambda: np.zeros(3))
    wxyz: np.ndarray = field(default_factory=lambda: np.array([1.0, 0.0, 0.0, 0.0]))
    visible: bool = True
    pose_updates: int = 0  # how many Set{Position,Orientation} messages touched it
    pose_time: float = 0.0  # time.perf_counter() when the last one arrived

    def local_matrix(self) -> np.ndarray:
        return pose_matrix(self.position, self.wxyz)


@dataclass
class GuiComponent:
    uuid: str
    type: str  # GuiSliderMessage, GuiButtonMessage, ...
    label: str | None
    value: Any
    container_uuid: str | None
    props: dict

    @property
    def kind(self) -> str:
        """'slider', 'button', 'markdown', ... (the message name without Gui/Message)."""
        k = self.type
        if k.startswith("Gui"):
            k = k[3:]
        if k.endswith("Message"):
            k = k[: -len("Message")]
        return re.sub(r"(?<!^)(?=[A-Z])", "_", k).lower()

    @property
    def text(self) -> str:
        """Visible text: markdown / html content, label, or the value for text fields."""
        p = self.props
        for key in ("_markdown", "content"):
            if key in p and isinstance(p[key], str):
                return p[key]
        return self.label or ""


_SCENE_CREATE_SKIP = {"RemoveSceneNodeMessage"}


def _resolve_binary(obj: Any, buffers: list[memoryview]) -> Any:
    if isinstance(obj, dict):
        if "__binary_index" in obj and "dtype" in obj and len(obj) == 2:
            return np.frombuffer(buffers[obj["__binary_index"]], dtype=np.dtype(obj["dtype"]))
        return {k: _resolve_binary(v, buffers) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_resolve_binary(v, buffers) for v in obj]
    return obj


def decode_frame(data: bytes) -> tuple[list[dict], float | None]:
    """Decode one server->client frame into (messages, timestampSec)."""
    if len(data) < 16:
        raise ClientError(f"short frame ({len(data)} bytes)")
    raw_len = int.from_bytes(data[0:8], "little")
    comp_len = int.from_bytes(data[8:16], "little")
    inner = zstandard.ZstdDecompressor().decompress(data[16 : 16 + comp_len], max_output_size=raw_len)
    payload = msgpack.unpackb(inner, raw=False, strict_map_key=False)
    lengths = payload.get("binaryBufferLengths") or ()
    messages = payload.get("messages") or []
    if lengths:
        view = memoryview(data)
        offset = 16 + comp_len
        buffers = []
        for n in lengths:
            offset += (8 - offset % 8) % 8
            buffers.append(view[offset : offset + n])
            offset += n
        messages = [_resolve_binary(m, buffers) for m in messages]
    return messages, payload.get("timestampSec")


# --------------------------------------------------------------------- client


def _ws_url(url: str, token: str | None = None) -> str:
    """The websocket URL of a page URL: its `?websocket=` parameter when it has one (as viser's
    page does: an operator URL), else the page's own address; `token` joins the query."""
    parts = urlsplit(url if "://" in url else "ws://" + url)
    if parts.query.startswith("websocket="):
        return _ws_url(unquote(parts.query[len("websocket="):]), token)
    scheme = {"http": "ws", "https": "wss", "ws": "ws", "wss": "wss"}.get(parts.scheme)
    if scheme is None:
        raise ClientError(f"not a server URL: {url!r}")
    query = parts.query if token is None else "&".join(q for q in (parts.query, f"token={token}") if q)
    return urlunsplit((scheme, parts.netloc, parts.path or "/", query, ""))


_MISMATCH = re.compile(r"Client:\s*'?([^,']*)'?,\s*Server:\s*'?([^\s']+)'?")


class Client:
    """A headless viser client. Use :meth:`connect` (or ``Client(url)``), preferably as a context manager."""

    def __init__(
        self,
        url: str,
        timeout: float = 10.0,
        version: str | None = None,
        image_size: tuple[int, int] = (1280, 720),
        max_size: int = 512 * 1024 * 1024,
        token: str | None = None,
    ) -> None:
        from websockets.exceptions import InvalidHandshake, InvalidURI
        from websockets.sync.client import connect as ws_connect

        self.url = url
        self.version = version or _default_viser_version()
        self.subprotocol = f"viser-v{self.version}"
        self._cond = threading.Condition()
        self._nodes: dict[str, dict[str, Node]] = {}  # name -> owner -> variant
        self._gui: dict[str, GuiComponent] = {}
        self._listeners: list[Callable[[dict], None]] = []
        self.replay_done = False
        self.frames = 0  # server frames received
        self.messages_received = 0
        self.close_code: int | None = None
        self.close_reason: str = ""
        self.camera: dict[str, Any] = {}  # last Set{Camera*} values seen (position, look_at, up_direction, fov ...)
        self._closing = False
        self._send_lock = threading.Lock()
        try:
            self._ws = ws_connect(
                _ws_url(url, token),  # token: operator (docs/sharing.md)
                subprotocols=[self.subprotocol],
                max_size=max_size,
                open_timeout=timeout,
                close_timeout=2.0,
                compression=None,
            )
        except (OSError, InvalidHandshake, InvalidURI, TimeoutError) as e:
            raise ClientError(f"cannot connect to {url}: {e}") from e
        chosen = self._ws.subprotocol
        if chosen is not None and chosen != self.subprotocol:
            self._ws.close()
            raise ClientError(
                f"server speaks a different viser version: it answered {chosen!r}, this client offered "
                f"{self.subprotocol!r} (pass version=... or install the server's viser version)"
            )
        self._reader = threading.Thread(target=self._read_loop, name="cinegen-client-reader", daemon=True)
        self._reader.start()
        w, h = image_size
        self.set_camera(position=(1.0, -1.0, 0.8), look_at=(0.0, 0.0, 0.2), image_size=(w, h))
        # The server answers every accepted connection with at least a ReplayDoneMessage; a rejected one is
        # closed (1002 on a version mismatch). Wait for either so errors surface here, not later.
        try:
            self._wait(lambda: self.frames > 0, timeout, "the first frame from the server")
        except ClientError:
            self.close()
            raise

    @classmethod
    def connect(cls, url: str, timeout: float = 10.0, **kwargs: Any) -> "Client":
        """Connect to a server URL (http://, ws://, or host:port). Raises :class:`ClientError`."""
        return cls(url, timeout=timeout, **kwargs)

    # ------------------------------------------------------------- plumbing

    def __enter__(self) -> "Client":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def close(self) -> None:
        """Disconnect and join the reader thread (idempotent)."""
        self._closing = True
        try:
            self._ws.close()
        except Exception:
            pass
        if self._reader.is_alive() and threading.current_thread() is not self._reader:
            self._reader.join(timeout=5.0)

    @property
    def connected(self) -> bool:
        return self.close_code is None and self._reader.is_alive()

    def add_listener(self, fn: Callable[[dict], None]) -> None:
        """Call ``fn(message_dict)`` from the reader thread for every server message (after it is applied)."""
        self._listeners.append(fn)

    def remove_listener(self, fn: Callable[[dict], None]) -> None:
        self._listeners.remove(fn)

    def _read_loop(self) -> None:
        from websockets.exceptions import ConnectionClosed

        try:
            while True:
                data = self._ws.recv()
                if isinstance(data, str):
                    continue
                messages, _ = decode_frame(data)
                now = time.perf_counter()
                with self._cond:
                    for m in messages:
                        self._apply(m, now)
                    self.frames += 1
                    self.messages_received += len(messages)
                    self._cond.notify_all()
                for fn in list(self._listeners):
                    for m in messages:
                        try:
                            fn(m)
                        except Exception:  # a listener must not kill the reader
                            pass
        except ConnectionClosed as e:
            rcvd = e.rcvd
            code = rcvd.code if rcvd is not None else 1006
            reason = rcvd.reason if rcvd is not None else ""
        except Exception as e:  # decoding error or socket error
            code, reason = 1006, f"client error: {type(e).__name__}: {e}"
        with self._cond:
            self.close_code = code
            self.close_reason = reason
            self._cond.notify_all()

    def _closed_error(self) -> ClientError:
        if self.close_code == 1002 and "ersion" in self.close_reason:
            m = _MISMATCH.search(self.close_reason)
            server = m.group(2) if m else "?"
            return ClientError(
                f"server speaks a different viser version ({server}) than this client ({self.version}); "
                f"it closed the connection: {self.close_reason!r}. Use Client.connect(url, version={server!r}) "
                f"or install viser=={server}."
            )
        if self._closing:
            return ClientError("client closed")
        return ClientError(f"connection closed by the server (code {self.close_code}: {self.close_reason!r})")

    def _wait(self, pred: Callable[[], Any], timeout: float | None, what: str) -> Any:
        deadline = None if timeout is None else time.monotonic() + timeout
        with self._cond:
            while True:
                v = pred()
                if v:
                    return v
                if self.close_code is not None:
                    raise self._closed_error()
                left = None if deadline is None else deadline - time.monotonic()
                if left is not None and left <= 0:
                    raise ClientTimeout(f"timed out after {timeout} s waiting for {what}")
                self._cond.wait(left)

    def wait_for(self, predicate: Callable[[], Any], timeout: float = 10.0, what: str | None = None) -> Any:
        """Block until ``predicate()`` is truthy (re-checked after each server frame; scene state is consistent
        inside it: one server frame is applied atomically). Returns its value; raises ClientTimeout/ClientError."""
        return self._wait(predicate, timeout, what or getattr(predicate, "__name__", "a condition"))

    def wait_for_scene(self, timeout: float = 10.0) -> None:
        """Block until the initial replay of the scene is complete (ReplayDoneMessage)."""
        self._wait(lambda: self.replay_done, timeout, "the scene replay (ReplayDoneMessage)")

    def wait_frames(self, n: int = 1, timeout: float = 10.0) -> None:
        """Block until ``n`` more server frames arrived."""
        target = self.frames + n
        self._wait(lambda: self.frames >= target, timeout, f"{n} more frames")

    def send(self, message: dict) -> None:
        """Send one raw client->server message (a dict with a ``type`` key). For scripts and fuzzing."""
        self.send_bytes(msgpack.packb(message, use_bin_type=True))

    def send_bytes(self, data: bytes) -> None:
        from websockets.exceptions import ConnectionClosed

        try:
            with self._send_lock:
                self._ws.send(data)
        except ConnectionClosed as e:
            # Let the reader record the close frame (code and reason) before we describe it.
            if threading.current_thread() is not self._reader:
                self._reader.join(timeout=2.0)
            if self.close_code is None:
                self.close_code = e.rcvd.code if e.rcvd is not None else 1006
                self.close_reason = e.rcvd.reason if e.rcvd is not None else ""
            raise self._closed_error() from e

    # ------------------------------------------------------------- applying server messages

    def _variant(self, name: str, owner: str, create_type: str | None = None) -> Node:
        variants = self._nodes.setdefault(name, {})
        v = variants.get(owner)
        if v is None:
            v = variants[owner] = Node(name=name, type=create_type, owner=owner)
        return v

    def _apply(self, m: dict, now: float) -> None:
        t = m.get("type", "")
        if t == "ReplayDoneMessage":
            self.replay_done = True
        elif t == "SetPositionMessage":
            v = self._variant(m["name"], m.get("owner", ""))
            v.position = np.asarray(m["position"], dtype=float)
            v.pose_updates += 1
            v.pose_time = now
        elif t == "SetOrientationMessage":
            v = self._variant(m["name"], m.get("owner", ""))
            v.wxyz = np.asarray(m["wxyz"], dtype=float)
            v.pose_updates += 1
            v.pose_time = now
        elif t == "RemoveSceneNodeMessage":
            variants = self._nodes.get(m["name"])
            if variants is not None:
                variants.pop(m.get("owner", ""), None)
                if not variants:
                    del self._nodes[m["name"]]
        elif t == "SceneNodeUpdateMessage":
            v = self._variant(m["name"], m.get("owner", ""))
            v.props.update(m.get("updates") or {})
        elif t == "SetSceneNodeVisibilityMessage":
            self._variant(m["name"], m.get("owner", "")).visible = bool(m["visible"])
        elif "props" in m and "name" in m and "uuid" not in m:
            # A scene node creation message (FrameMessage, MeshMessage, TransformControlsMessage ...): the node
            # starts at the identity pose; Set{Position,Orientation} follow.
            owner = m.get("owner", "")
            node = Node(name=m["name"], type=t, owner=owner, virtual=bool(m.get("virtual", False)), props=dict(m["props"]))
            self._nodes.setdefault(m["name"], {})[owner] = node
        elif t == "GuiRemoveMessage":
            self._gui.pop(m["uuid"], None)
        elif t == "ResetGuiMessage":
            self._gui.clear()
        elif t == "GuiUpdateMessage":
            g = self._gui.get(m["uuid"])
            if g is not None:
                for k, val in (m.get("updates") or {}).items():
                    if k == "value":
                        g.value = val
                    else:
                        g.props[k] = val
                        if k == "label":
                            g.label = val
        elif t.startswith("Gui") and "uuid" in m and "props" in m:
            props = dict(m["props"])
            self._gui[m["uuid"]] = GuiComponent(
                uuid=m["uuid"],
                type=t,
                label=props.get("label"),
                value=m.get("value"),
                container_uuid=m.get("container_uuid"),
                props=props,
            )
        elif t.startswith("SetCamera"):
            for k, val in m.items():
                if k not in ("type", "initial"):
                    key = "up_direction" if t == "SetCameraUpDirectionMessage" else k
                    self.camera[key] = val

    # ------------------------------------------------------------- scene queries

    def _effective(self, name: str) -> Node | None:
        variants = self._nodes.get(name)
        if not variants:
            return None
        # viser's display rule: real client-owned > real broadcast > virtual client > virtual broadcast.
        return sorted(variants.values(), key=lambda v: (v.virtual, v.owner == ""))[0]

    def nodes(self) -> list[str]:
        """Names of all scene nodes currently known, sorted."""
        with self._cond:
            return sorted(self._nodes)

    def node(self, name: str) -> Node:
        """The effective variant of a node (a copy); ClientError if unknown."""
        with self._cond:
            n = self._effective(name)
            if n is None:
                raise ClientError(f"no scene node {name!r} (known: {len(self._nodes)} nodes)")
            return Node(**{**n.__dict__, "props": dict(n.props), "position": n.position.copy(), "wxyz": n.wxyz.copy()})

    def has_node(self, name: str) -> bool:
        with self._cond:
            return name in self._nodes

    def robots(self) -> list[str]:
        """Robot names, from nodes named ``/robots/<robot>/...``."""
        with self._cond:
            out = {n.split("/")[2] for n in self._nodes if n.startswith("/robots/") and len(n.split("/")) > 2}
        return sorted(out)

    def _children(self, robot: str, kind: str) -> list[str]:
        prefix = f"/robots/{robot}/{kind}/"
        with self._cond:
            ids = [n[len(prefix) :] for n in self._nodes if n.startswith(prefix) and "/" not in n[len(prefix) :]]
        return sorted(ids, key=_natural_key)

    def links(self, robot: str) -> list[str]:
        """Ids of ``/robots/<robot>/links/<id>`` nodes (natural sort: 2 before 10)."""
        return self._children(robot, "links")

    def gizmos(self, robot: str) -> list[str]:
        """Ids of ``/robots/<robot>/gizmos/<id>`` nodes."""
        return self._children(robot, "gizmos")

    def local_pose(self, name: str) -> np.ndarray:
        """4x4 pose of a node relative to its parent node, as last published."""
        with self._cond:
            n = self._effective(name)
            if n is None:
                raise ClientError(f"no scene node {name!r}")
            return n.local_matrix()

    def _world_locked(self, name: str) -> np.ndarray:
        t = np.eye(4)
        parts = name.strip("/").split("/")
        for i in range(1, len(parts) + 1):
            n = self._effective("/" + "/".join(parts[:i]))
            if n is not None:
                t = t @ n.local_matrix()
        return t

    def pose(self, name: str) -> np.ndarray:
        """4x4 world pose of a node (composed with its ancestors' poses, as the browser draws it)."""
        with self._cond:
            if self._effective(name) is None:
                raise ClientError(f"no scene node {name!r}")
            return self._world_locked(name)

    def poses(self, names: Iterable[str] | None = None) -> dict[str, np.ndarray]:
        """World poses of several nodes (all by default) taken from one consistent snapshot."""
        with self._cond:
            names = list(self._nodes) if names is None else list(names)
            return {n: self._world_locked(n) for n in names if n in self._nodes}

    def pose_updates(self, name: str) -> int:
        """How many pose messages for this node arrived so far (to wait for 'the next' one)."""
        with self._cond:
            n = self._effective(name)
            return 0 if n is None else n.pose_updates

    # ------------------------------------------------------------- driving the scene

    def set_camera(
        self,
        position: Sequence[float] = (1.0, -1.0, 0.8),
        look_at: Sequence[float] = (0.0, 0.0, 0.0),
        up: Sequence[float] = (0.0, 0.0, 1.0),
        fov: float = 0.75,
        image_size: tuple[int, int] = (1280, 720),
        near: float = 0.01,
        far: float = 1000.0,
    ) -> None:
        """Report a viewer camera (ViewerCameraMessage). The first one makes the server treat us as a client."""
        pos = np.asarray(position, float)
        tgt = np.asarray(look_at, float)
        upv = np.asarray(up, float)
        # OpenCV convention (x right, y down, z forward), as viser's client reports it.
        z = tgt - pos
        z /= np.linalg.norm(z) or 1.0
        x = np.cross(z, upv)  # right = forward x up
        if np.linalg.norm(x) < 1e-9:
            x = np.cross(z, [1.0, 0.0, 0.0])
        x /= np.linalg.norm(x)
        y = np.cross(z, x)
        wxyz = matrix_to_quat(np.stack([x, y, z], axis=1))
        w, h = image_size
        self.send(
            {
                "type": "ViewerCameraMessage",
                "wxyz": [float(v) for v in wxyz],
                "position": [float(v) for v in pos],
                "fov": float(fov),
                "near": float(near),
                "far": float(far),
                "image_height": int(h),
                "image_width": int(w),
                "look_at": [float(v) for v in tgt],
                "up_direction": [float(v) for v in upv],
            }
        )

    def _gizmo(self, name: str) -> Node:
        n = self._effective(name)
        if n is None:
            raise ClientError(f"no scene node {name!r}")
        if n.type not in (None, "TransformControlsMessage"):
            raise ClientError(f"{name!r} is a {n.type}, not a gizmo (TransformControlsMessage)")
        return n

    def _to_local(self, name: str, pose: Any) -> tuple[list[float], list[float]]:
        parent = name.rstrip("/").rsplit("/", 1)[0]
        world_parent = self._world_locked(parent) if parent else np.eye(4)
        current_world = self._world_locked(name) if name in self._nodes else np.eye(4)
        pos, wxyz = _as_pose(pose, current_world)
        local = np.linalg.inv(world_parent) @ pose_matrix(pos, wxyz)
        lp, lq = matrix_to_pose(local)
        return list(lp), list(lq)

    def drag_start(self, name: str) -> None:
        """TransformControlsDragStartMessage for gizmo ``name``."""
        with self._cond:
            owner = self._gizmo(name).owner
        self.send({"type": "TransformControlsDragStartMessage", "name": name, "owner": owner})

    def drag_update(self, name: str, pose: Any, strict: bool = True) -> None:
        """One TransformControlsUpdateMessage. ``pose``: world 4x4, (position, wxyz) or a 3-vector (keeps the
        current orientation). The local mirror of the gizmo moves too (the server does not echo it to us)."""
        with self._cond:
            if strict or name in self._nodes:
                n = self._gizmo(name)
                owner = n.owner
                pos, wxyz = self._to_local(name, pose)
                n.position = np.asarray(pos)
                n.wxyz = np.asarray(wxyz)
            else:
                owner = ""
                p, q = _as_pose(pose, np.eye(4))
                pos, wxyz = list(p), list(q)
        self.send({"type": "TransformControlsUpdateMessage", "name": name, "wxyz": wxyz, "position": pos, "owner": owner})

    def drag_end(self, name: str) -> None:
        with self._cond:
            owner = self._gizmo(name).owner
        self.send({"type": "TransformControlsDragEndMessage", "name": name, "owner": owner})

    def drag(self, name: str, poses: Iterable[Any], interval: float = 0.0) -> None:
        """Drag gizmo ``name`` along ``poses`` (world frame; 4x4, (position, wxyz) or 3-vectors): start, one
        update per pose (``interval`` seconds apart), end."""
        self.drag_start(name)
        try:
            for i, p in enumerate(poses):
                if i and interval > 0:
                    time.sleep(interval)
                self.drag_update(name, p)
        finally:
            if self.close_code is None:
                self.drag_end(name)

    def click(self, name: str, ray_origin=(0.0, 0.0, 1.0), ray_direction=(0.0, 0.0, -1.0), screen_pos=(0.5, 0.5)) -> None:
        """SceneNodeClickMessage on node ``name`` (only fires if the server registered a click callback)."""
        with self._cond:
            n = self._effective(name)
            owner = n.owner if n is not None else ""
        self.send(
            {
                "type": "SceneNodeClickMessage",
                "name": name,
                "instance_index": None,
                "ray_origin": [float(v) for v in ray_origin],
                "ray_direction": [float(v) for v in ray_direction],
                "screen_pos": [float(v) for v in screen_pos],
                "modifier": None,
                "owner": owner,
            }
        )

    # ------------------------------------------------------------- GUI

    def gui_components(self) -> list[GuiComponent]:
        """All GUI components (copies), in server order (props.order)."""
        with self._cond:
            comps = [GuiComponent(**{**g.__dict__, "props": dict(g.props)}) for g in self._gui.values()]
        return sorted(comps, key=lambda g: (g.props.get("order", 0.0)))

    def gui_labels(self) -> list[str]:
        """Labels of all labelled GUI components."""
        return [g.label for g in self.gui_components() if g.label]

    def gui_texts(self) -> list[str]:
        """Markdown / HTML contents of the GUI (joint tables, status panels ...)."""
        return [g.text for g in self.gui_components() if g.kind in ("markdown", "html")]

    def gui(self, label: str, kind: str | None = None) -> GuiComponent:
        """The one GUI component with this label (optionally of this kind: 'slider', 'button' ...)."""
        with self._cond:
            hits = [g for g in self._gui.values() if g.label == label and (kind is None or _kind(g) == kind)]
            if not hits:
                labels = sorted({g.label for g in self._gui.values() if g.label})
                raise ClientError(f"no GUI component labelled {label!r}{' of kind ' + kind if kind else ''}; labels: {labels}")
            if len(hits) > 1:
                raise ClientError(f"{len(hits)} GUI components are labelled {label!r}: {[g.type for g in hits]}; pass uuid=")
            g = hits[0]
            return GuiComponent(**{**g.__dict__, "props": dict(g.props)})

    def gui_value(self, label: str) -> Any:
        """Current value of the GUI component labelled ``label``."""
        return self.gui(label).value

    def press(self, label: str | None = None, uuid: str | None = None) -> None:
        """Click the GUI button labelled ``label`` (or with this uuid)."""
        if uuid is None:
            g = self.gui(label, kind="button")
            uuid = g.uuid
        self.send({"type": "GuiUpdateMessage", "uuid": uuid, "updates": {"value": True}})

    def set_value(self, label: str | None, value: Any, uuid: str | None = None) -> None:
        """Set the value of a slider / number / checkbox / dropdown / text field, as a user would."""
        with self._cond:
            if uuid is None:
                hits = [g for g in self._gui.values() if g.label == label and _kind(g) not in ("button", "markdown", "html")]
                if len(hits) != 1:
                    raise ClientError(
                        f"{'no' if not hits else len(hits)} input component(s) labelled {label!r}; "
                        f"labels: {sorted({g.label for g in self._gui.values() if g.label})}"
                    )
                g = hits[0]
            else:
                g = self._gui.get(uuid)
                if g is None:
                    raise ClientError(f"no GUI component {uuid!r}")
            if isinstance(value, np.generic):
                value = value.item()
            if isinstance(value, (tuple, np.ndarray)):
                value = [v.item() if isinstance(v, np.generic) else v for v in value]
            g.value = value
            uuid = g.uuid
        self.send({"type": "GuiUpdateMessage", "uuid": uuid, "updates": {"value": value}})


# --------------------------------------------------------------------- a server subprocess


def free_port(host: str = "127.0.0.1") -> int:
    """A TCP port that was free a moment ago (bind to port 0, read it, close)."""
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return s.getsockname()[1]


class ServerProcess:
    """``cinegen serve FILE... --host 127.0.0.1 --port P`` in the background, for scripts, tests, benchmarks.

    Ready when the server printed its URL and a client gets a scene with at least one robot.
    ``stop()`` sends SIGINT (Ctrl-C) and kills after ``grace`` seconds. ``lines`` holds its output.
    Usable as a context manager.
    """

    def __init__(
        self,
        files: Sequence[Any] = (),
        port: int | None = None,
        rate: float | None = None,
        startup: float = 60.0,
        extra_args: Sequence[str] = (),
        cwd: Any = None,
    ) -> None:
        import os
        import subprocess
        import sys

        self.port = port or free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        cmd = [sys.executable, "-m", "cinegen_app.cli", "serve", *map(str, files), "--host", "127.0.0.1", "--port", str(self.port)]
        if rate is not None:
            cmd += ["--rate", str(rate)]
        self.cmd = cmd + list(extra_args)
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        self.proc = subprocess.Popen(
            self.cmd, cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env, start_new_session=True
        )
        self.lines: list[str] = []
        self._url_seen = threading.Event()
        self._drain = threading.Thread(target=self._read, name="cinegen-serve-output", daemon=True)
        self._drain.start()
        try:
            self._wait_ready(startup)
        except BaseException:
            self.stop()
            raise

    def _read(self) -> None:
        assert self.proc.stdout is not None
        pat = re.compile(rf"(http|ws)://[^\s]*:{self.port}\b")
        for line in self.proc.stdout:
            self.lines.append(line.rstrip("\n"))
            if pat.search(line):
                self._url_seen.set()

    @property
    def output(self) -> str:
        return "\n".join(self.lines[-200:])

    def alive(self) -> bool:
        return self.proc.poll() is None

    def _wait_ready(self, timeout: float) -> None:
        deadline = time.monotonic() + timeout
        while not self._url_seen.wait(0.1):
            if not self.alive():
                raise ClientError(f"`{' '.join(self.cmd)}` exited with {self.proc.returncode}:\n{self.output}")
            if time.monotonic() > deadline:
                raise ClientError(f"`{' '.join(self.cmd)}` printed no URL within {timeout} s:\n{self.output}")
        while True:  # the URL is printed when viser listens; wait for a complete scene
            try:
                with Client.connect(self.url, timeout=5) as c:
                    c.wait_for_scene(10)
                    if c.robots():
                        return
            except ClientError:
                pass
            if not self.alive():
                raise ClientError(f"`{' '.join(self.cmd)}` exited with {self.proc.returncode}:\n{self.output}")
            if time.monotonic() > deadline:
                raise ClientError(f"{self.url} never served a scene with robots:\n{self.output}")
            time.sleep(0.2)

    def stop(self, grace: float = 10.0) -> int | None:
        """Ctrl-C, wait up to ``grace`` s, then SIGKILL. Returns the exit status."""
        import os
        import signal
        import subprocess

        if self.alive():
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(grace)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait(5)
        self._drain.join(timeout=2)
        return self.proc.returncode

    def __enter__(self) -> "ServerProcess":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.stop()


def _kind(g: GuiComponent) -> str:
    return g.kind


def _natural_key(s: str) -> list:
    return [int(p) if p.isdigit() else p for p in re.split(r"(\d+)", s)]
