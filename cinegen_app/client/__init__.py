"""Headless websocket client for a running CINEGEN (viser) server: connect, mirror, drive.

    from cinegen_app.client import Client
    with Client.connect("http://127.0.0.1:8080") as c:
        c.wait_for_scene()
        robot = c.robots()[0]

Modules: `wire` (viser's frame format, docs/viser-wire.md), `mirror` (the scene and GUI copy,
pose helpers), `client` (the `Client`). See docs/client.md for the API. The server subprocess
harness for scripts and tests is `cinegen_app.testing.ServerProcess`.
"""

from __future__ import annotations

from .client import Client
from .errors import ClientError, ClientTimeout
from .mirror import GuiComponent, Node, SceneMirror, matrix_to_pose, matrix_to_quat, pose_matrix, quat_to_matrix
from .wire import decode_frame, decode_scene_file

__all__ = [
    "Client",
    "ClientError",
    "ClientTimeout",
    "Node",
    "GuiComponent",
    "SceneMirror",
    "decode_frame",
    "decode_scene_file",
    "pose_matrix",
    "matrix_to_pose",
    "matrix_to_quat",
    "quat_to_matrix",
]
