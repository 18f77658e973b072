"""The headless client: connects to a running CINEGEN (viser) server, waits, queries and drives it.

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
msgspec + zstandard (all of them viser's own dependencies); usable from scripts, demos and tests.
"""

from __future__ import annotations

import threading
import time
from typing import Any, Callable, Iterable, Sequence

import numpy as np

from ..rotations import look_at as gl_look_at
from .errors import ClientError, ClientTimeout
from .mirror import GuiComponent, Node, SceneMirror, as_pose, matrix_to_pose, matrix_to_quat, pose_matrix
from .wire import decode_frame, default_viser_version, encode_message, server_version_in, subprotocol, ws_url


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
        self.version = version or default_viser_version()
        self.subprotocol = subprotocol(self.version)
        self._cond = threading.Condition()
        self._mirror = SceneMirror()  # guarded by self._cond
        self._listeners: list[Callable[[dict], None]] = []
        self.frames = 0  # server frames received
        self.messages_received = 0
        self.close_code: int | None = None
        self.close_reason: str = ""
        self._closing = False
        self._send_lock = threading.Lock()
        try:
            self._ws = ws_connect(
                ws_url(url, token),  # token: operator (docs/sharing.md)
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
    def replay_done(self) -> bool:
        """True once the server finished replaying its scene to us (ReplayDoneMessage)."""
        return self._mirror.replay_done

    @property
    def camera(self) -> dict[str, Any]:
        """The last Set{Camera*} values seen (position, look_at, up_direction, fov ...)."""
        return self._mirror.camera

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
                        self._mirror.apply(m, now)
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
            server = server_version_in(self.close_reason) or "?"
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
        self.send_bytes(encode_message(message))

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

    # ------------------------------------------------------------- scene queries

    def nodes(self) -> list[str]:
        """Names of all scene nodes currently known, sorted."""
        with self._cond:
            return sorted(self._mirror.nodes)

    def node(self, name: str) -> Node:
        """The effective variant of a node (a copy); ClientError if unknown."""
        with self._cond:
            n = self._mirror.effective(name)
            if n is None:
                raise ClientError(f"no scene node {name!r} (known: {len(self._mirror.nodes)} nodes)")
            return Node(**{**n.__dict__, "props": dict(n.props), "position": n.position.copy(), "wxyz": n.wxyz.copy()})

    def has_node(self, name: str) -> bool:
        with self._cond:
            return name in self._mirror.nodes

    def robots(self) -> list[str]:
        """Robot names, from nodes named ``/robots/<robot>/...``."""
        with self._cond:
            out = {n.split("/")[2] for n in self._mirror.nodes if n.startswith("/robots/") and len(n.split("/")) > 2}
        return sorted(out)

    def links(self, robot: str) -> list[str]:
        """Ids of ``/robots/<robot>/links/<id>`` nodes (natural sort: 2 before 10)."""
        with self._cond:
            return self._mirror.children(robot, "links")

    def gizmos(self, robot: str) -> list[str]:
        """Ids of ``/robots/<robot>/gizmos/<id>`` nodes."""
        with self._cond:
            return self._mirror.children(robot, "gizmos")

    def local_pose(self, name: str) -> np.ndarray:
        """4x4 pose of a node relative to its parent node, as last published."""
        with self._cond:
            n = self._mirror.effective(name)
            if n is None:
                raise ClientError(f"no scene node {name!r}")
            return n.local_matrix()

    def pose(self, name: str) -> np.ndarray:
        """4x4 world pose of a node (composed with its ancestors' poses, as the browser draws it)."""
        with self._cond:
            if self._mirror.effective(name) is None:
                raise ClientError(f"no scene node {name!r}")
            return self._mirror.world(name)

    def poses(self, names: Iterable[str] | None = None) -> dict[str, np.ndarray]:
        """World poses of several nodes (all by default) taken from one consistent snapshot."""
        with self._cond:
            names = list(self._mirror.nodes) if names is None else list(names)
            return {n: self._mirror.world(n) for n in names if n in self._mirror.nodes}

    def pose_updates(self, name: str) -> int:
        """How many pose messages for this node arrived so far (to wait for 'the next' one)."""
        with self._cond:
            n = self._mirror.effective(name)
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
        # viser's client reports the camera in the OpenCV convention (x right, y down, z forward):
        # the OpenGL look-at frame (x right, y up, z toward the viewer) with y and z flipped.
        wxyz = matrix_to_quat(gl_look_at(pos, tgt, upv) @ np.diag([1.0, -1.0, -1.0]))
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
        n = self._mirror.effective(name)
        if n is None:
            raise ClientError(f"no scene node {name!r}")
        if n.type not in (None, "TransformControlsMessage"):
            raise ClientError(f"{name!r} is a {n.type}, not a gizmo (TransformControlsMessage)")
        return n

    def _to_local(self, name: str, pose: Any) -> tuple[list[float], list[float]]:
        parent = name.rstrip("/").rsplit("/", 1)[0]
        world_parent = self._mirror.world(parent) if parent else np.eye(4)
        current_world = self._mirror.world(name) if name in self._mirror.nodes else np.eye(4)
        pos, wxyz = as_pose(pose, current_world)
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
            if strict or name in self._mirror.nodes:
                n = self._gizmo(name)
                owner = n.owner
                pos, wxyz = self._to_local(name, pose)
                n.position = np.asarray(pos)
                n.wxyz = np.asarray(wxyz)
            else:
                owner = ""
                p, q = as_pose(pose, np.eye(4))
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
            n = self._mirror.effective(name)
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
            comps = [GuiComponent(**{**g.__dict__, "props": dict(g.props)}) for g in self._mirror.gui.values()]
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
            hits = [g for g in self._mirror.gui.values() if g.label == label and (kind is None or g.kind == kind)]
            if not hits:
                labels = sorted({g.label for g in self._mirror.gui.values() if g.label})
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
                hits = [g for g in self._mirror.gui.values() if g.label == label and g.kind not in ("button", "markdown", "html")]
                if len(hits) != 1:
                    raise ClientError(
                        f"{'no' if not hits else len(hits)} input component(s) labelled {label!r}; "
                        f"labels: {sorted({g.label for g in self._mirror.gui.values() if g.label})}"
                    )
                g = hits[0]
            else:
                g = self._mirror.gui.get(uuid)
                if g is None:
                    raise ClientError(f"no GUI component {uuid!r}")
            if isinstance(value, np.generic):
                value = value.item()
            if isinstance(value, (tuple, np.ndarray)):
                value = [v.item() if isinstance(v, np.generic) else v for v in value]
            g.value = value
            uuid = g.uuid
        self.send({"type": "GuiUpdateMessage", "uuid": uuid, "updates": {"value": value}})
