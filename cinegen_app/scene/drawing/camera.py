"""The grid and the cameras: framing the robots, aiming new clients, the browser view for camera-frame sensors.

`Camera.frame(robots)` sizes the grid to the robots and aims every camera at them (a 3/4
view). The latest camera a client reports gives `base_R_camera` (OpenGL axes: x right, y
up, z toward the viewer) to the serial sensors moving in the "camera" frame.
"""

from __future__ import annotations

import logging
from typing import Callable, Iterable

import numpy as np
import viser

from ...rotations import look_at
from ...sensors.gizmo import validate_pose
from ...geometry import meshes

log = logging.getLogger(__name__)

#: OpenCV camera axes (viser's report) -> OpenGL camera axes.
CV_TO_GL = np.diag([1.0, -1.0, -1.0])


class Camera:
    """The grid, the initial and per-client cameras, and the latest base_R_camera."""

    def __init__(self, server: viser.ViserServer, sensors: Callable[[], Iterable]):
        self.server = server
        self.sensors = sensors  # the serial sensors that may follow the camera
        self.aimed: set[int] = set()  # clients whose camera was aimed at the robots
        self.home_camera: tuple[np.ndarray, np.ndarray] | None = None  # (position, look_at)
        self.camera_R: np.ndarray | None = None  # base_R_camera (OpenGL) of the latest camera
        self.grid = None

    def setup(self) -> None:
        sc = self.server.scene
        sc.set_up_direction("+z")
        self.grid = sc.add_grid("/grid", width=2.0, height=2.0, cell_size=0.1, section_size=0.5, plane="xy",
                                position=(0.0, 0.0, 0.0))
        self.server.on_client_connect(self._on_connect)
        self.server.on_client_disconnect(lambda client: self.aimed.discard(client.client_id))

    def _on_connect(self, client) -> None:
        @client.camera.on_update
        def _(cam) -> None:
            try:
                self.camera_to_sensors(cam)
                if client.client_id not in self.aimed:
                    # the client's first camera report: its camera state exists now, so it
                    # can be aimed at the robots (new clients also get server.initial_camera);
                    # a browser answers with its new camera
                    self.aimed.add(client.client_id)
                    self.aim(client)
            except Exception:
                log.debug("camera update", exc_info=True)

    def frame(self, robots: list) -> None:
        """Size the grid to the robots (placement `offset`, `view.bounds`, `view.hull`) and
        aim the cameras at them (3/4 view)."""
        if not robots:
            return
        lo = np.min([np.asarray(r.offset) + r.view.bounds[0] for r in robots], axis=0)
        hi = np.max([np.asarray(r.offset) + r.view.bounds[1] for r in robots], axis=0)
        size = float(np.max(hi - lo)) or 0.1
        cell = meshes.nice_step(size / 8.0)
        reach = float(np.max(np.abs(np.concatenate([lo[:2], hi[:2]]))))
        width = 5 * cell * np.ceil(max(2.6 * reach, 1.6 * size, 10 * cell) / (5 * cell))
        self.grid = self.server.scene.add_grid(
            "/grid", width=float(width), height=float(width), cell_size=cell, section_size=5 * cell,
            plane="xy", position=(0.0, 0.0, 0.0), shadow_opacity=0.2)
        hull = np.vstack([np.asarray(r.offset) + r.view.hull for r in robots])
        pos, look = meshes.camera_for_bounds(lo, hi, points=hull)
        self.home_camera = (pos, look)
        ic = self.server.initial_camera
        ic.up = (0.0, 0.0, 1.0)
        ic.position = tuple(float(x) for x in pos)
        ic.look_at = tuple(float(x) for x in look)
        ic.near = float(max(1e-3, 0.01 * size))
        if self.camera_R is None:
            self.set_camera_R(look_at(pos, look))
        for client in list(self.server.get_clients().values()):
            if client.client_id in self.aimed:
                try:
                    self.aim(client)
                except Exception:
                    log.debug("aim camera", exc_info=True)

    def aim(self, client) -> None:
        if self.home_camera is None:
            return
        pos, look = self.home_camera
        cam = client.camera
        with client.atomic():
            cam.up_direction = (0.0, 0.0, 1.0)
            cam.position = tuple(float(x) for x in pos)
            cam.look_at = tuple(float(x) for x in look)

    def camera_to_sensors(self, cam) -> None:
        """Give camera-frame serial sensors base_R_camera of the client that last moved its
        camera (viser reports OpenCV axes, hence the flip). Robots are placed by translation
        only, so the world axes are every robot's base axes."""
        T = validate_pose((0.0, 0.0, 0.0), cam.wxyz)  # a client's report: validated
        R_world_cv = np.eye(3) if T is None else T[:3, :3]
        self.set_camera_R(R_world_cv @ CV_TO_GL)

    def set_camera_R(self, R_base_gl: np.ndarray) -> None:
        self.camera_R = np.array(R_base_gl, dtype=float)
        self.resend()

    def resend(self) -> None:
        """Give the latest camera to every sensor that follows it (after a rebuild)."""
        if self.camera_R is None:
            return
        for s in list(self.sensors()):
            fn = getattr(s, "set_camera", None)
            if fn is not None:
                fn(self.camera_R)
