"""The client's mirror of the server's scene and GUI: node and component records, updated per message.

Also the pose helpers (quaternion, position <-> 4 x 4 matrix) the client and its readers use."""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np

from ..rotations import matrix_to_quat_wxyz, quat_wxyz_to_matrix


def quat_to_matrix(wxyz: Sequence[float]) -> np.ndarray:
    """3x3 rotation of a (w, x, y, z) quaternion (normalised first; zero -> identity)."""
    q = np.asarray([float(v) for v in wxyz])
    n = math.sqrt(float(q @ q))
    if not n > 0.0 or not math.isfinite(n):
        return np.eye(3)
    return quat_wxyz_to_matrix(q)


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


def as_pose(p: Any, current: np.ndarray) -> tuple[tuple[float, ...], tuple[float, ...]]:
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
    """One GUI component as the server described it."""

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


class SceneMirror:
    """The client's copy of the server's scene (node variants) and GUI (components), updated by
    :meth:`apply` one server message at a time. Not locked: the client holds its lock around
    every call."""

    def __init__(self) -> None:
        self.nodes: dict[str, dict[str, Node]] = {}  # name -> owner -> variant
        self.gui: dict[str, GuiComponent] = {}
        self.camera: dict[str, Any] = {}  # last Set{Camera*} values seen (position, look_at, up_direction, fov ...)
        self.replay_done = False

    def variant(self, name: str, owner: str, create_type: str | None = None) -> Node:
        """The variant of node ``name`` owned by ``owner`` ("" = broadcast), created if new."""
        variants = self.nodes.setdefault(name, {})
        v = variants.get(owner)
        if v is None:
            v = variants[owner] = Node(name=name, type=create_type, owner=owner)
        return v

    def apply(self, m: dict, now: float) -> None:
        """Update the mirror with one server message (``now``: its arrival, perf_counter)."""
        t = m.get("type", "")
        if t == "ReplayDoneMessage":
            self.replay_done = True
        elif t == "SetPositionMessage":
            v = self.variant(m["name"], m.get("owner", ""))
            v.position = np.asarray(m["position"], dtype=float)
            v.pose_updates += 1
            v.pose_time = now
        elif t == "SetOrientationMessage":
            v = self.variant(m["name"], m.get("owner", ""))
            v.wxyz = np.asarray(m["wxyz"], dtype=float)
            v.pose_updates += 1
            v.pose_time = now
        elif t == "RemoveSceneNodeMessage":
            variants = self.nodes.get(m["name"])
            if variants is not None:
                variants.pop(m.get("owner", ""), None)
                if not variants:
                    del self.nodes[m["name"]]
        elif t == "SceneNodeUpdateMessage":
            v = self.variant(m["name"], m.get("owner", ""))
            v.props.update(m.get("updates") or {})
        elif t == "SetSceneNodeVisibilityMessage":
            self.variant(m["name"], m.get("owner", "")).visible = bool(m["visible"])
        elif "props" in m and "name" in m and "uuid" not in m:
            # A scene node creation message (FrameMessage, MeshMessage, TransformControlsMessage ...): the node
            # starts at the identity pose; Set{Position,Orientation} follow.
            owner = m.get("owner", "")
            node = Node(name=m["name"], type=t, owner=owner, virtual=bool(m.get("virtual", False)), props=dict(m["props"]))
            self.nodes.setdefault(m["name"], {})[owner] = node
        elif t == "GuiRemoveMessage":
            self.gui.pop(m["uuid"], None)
        elif t == "ResetGuiMessage":
            self.gui.clear()
        elif t == "GuiUpdateMessage":
            g = self.gui.get(m["uuid"])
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
            self.gui[m["uuid"]] = GuiComponent(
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

    def effective(self, name: str) -> Node | None:
        """The variant of node ``name`` the browser would display (None if unknown)."""
        variants = self.nodes.get(name)
        if not variants:
            return None
        # viser's display rule: real client-owned > real broadcast > virtual client > virtual broadcast.
        return sorted(variants.values(), key=lambda v: (v.virtual, v.owner == ""))[0]

    def world(self, name: str) -> np.ndarray:
        """4x4 world pose of node ``name``: its ancestors' local poses composed with its own."""
        t = np.eye(4)
        parts = name.strip("/").split("/")
        for i in range(1, len(parts) + 1):
            n = self.effective("/" + "/".join(parts[:i]))
            if n is not None:
                t = t @ n.local_matrix()
        return t

    def children(self, robot: str, kind: str) -> list[str]:
        """Ids of the ``/robots/<robot>/<kind>/<id>`` nodes, natural sort."""
        prefix = f"/robots/{robot}/{kind}/"
        ids = [n[len(prefix) :] for n in self.nodes if n.startswith(prefix) and "/" not in n[len(prefix) :]]
        return sorted(ids, key=natural_key)


def natural_key(s: str) -> list:
    """Sort key putting "2" before "10"."""
    return [int(p) if p.isdigit() else p for p in re.split(r"(\d+)", s)]
