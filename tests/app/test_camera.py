"""The camera: the initial 3/4 view sees the whole robot; camera-frame devices get the latest client camera."""

from __future__ import annotations

import time

import numpy as np

from cinegen_app.client import Client
from scene_sessions import delta, delta_app, wait_until, world_points_at_home  # noqa: F401 (fixtures)


def test_initial_camera_sees_the_whole_robot_from_three_quarters(delta):
    """Truth: pinhole projection with viser's default vertical fov (75 deg) and a 1400 x 900
    window: every drawn vertex at home projects inside the image and left of the GUI panel
    (the right 20 %), the robot spans more than a third of the image height (it fills the
    view), the camera looks down from the -y side (3/4 view); a connecting client is aimed at
    it (its camera messages carry the same pose)."""
    app, v = delta
    pos, look = app.camera.home_camera
    np.testing.assert_allclose(app.server.initial_camera.position, pos)
    pts = world_points_at_home(v)
    z = look - pos
    z /= np.linalg.norm(z)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)  # down
    rel = pts - pos
    depth = rel @ z
    assert depth.min() > 0
    t = np.tan(np.radians(75.0) / 2)
    ndc_x = (rel @ x) / depth / (t * 1400 / 900)
    ndc_y = (rel @ y) / depth / t
    assert ndc_x.min() > -1.0 and ndc_x.max() < 1.0 - 2 * 0.2
    assert ndc_y.min() > -1.0 and ndc_y.max() < 1.0
    # it fills the view: more than 60 % of the uncovered width or of the height
    assert max((ndc_x.max() - ndc_x.min()) / 1.6, (ndc_y.max() - ndc_y.min()) / 2) > 0.6
    assert pos[1] < look[1] and pos[2] > look[2]
    url = f"http://127.0.0.1:{app.server.get_port()}"
    with Client.connect(url) as cl:
        cl.wait_for(lambda: "position" in cl.camera and np.allclose(cl.camera["position"], pos, atol=1e-6)
                    and np.allclose(cl.camera.get("look_at", (0, 0, 0)), look, atol=1e-6),
                    what="camera aimed", timeout=10)


def test_camera_frame_devices_get_the_latest_client_camera(delta):
    """Truth: the OpenGL camera axes of a viewer at (0, -1, 0.2) + look-at (0, 0, 0.2), z up:
    right = +x, up = +z, toward the viewer = -y (the camera sits on the -y side); the scene
    gives it to every serial sensor as base_R_camera (robots are placed by translation only)."""
    app, v = delta

    class CamSensor:
        R = None

        def set_camera(self, R, convention="opengl"):
            CamSensor.R = np.asarray(R)

    v.sensors[99] = CamSensor()
    try:
        url = f"http://127.0.0.1:{app.server.get_port()}"
        with Client.connect(url) as cl:
            cl.wait_for_scene()
            time.sleep(0.2)
            # viser reports OpenCV camera axes (x right, y down, z forward) as wxyz
            from scipy.spatial.transform import Rotation
            R_cv = np.stack([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]], axis=1)
            x, y, z, w = Rotation.from_matrix(R_cv).as_quat()
            cl.send({"type": "ViewerCameraMessage", "wxyz": [float(w), float(x), float(y), float(z)], "position": [0.0, -1.0, 0.2],
                     "fov": 1.3, "near": 0.01, "far": 100.0, "image_height": 900, "image_width": 1400,
                     "look_at": [0.0, 0.0, 0.2], "up_direction": [0.0, 0.0, 1.0]})
            want = np.stack([[1.0, 0, 0], [0, 0, 1.0], [0, -1.0, 0]], axis=1)  # GL: right, up, back
            wait_until(lambda: CamSensor.R is not None and np.allclose(CamSensor.R, want, atol=1e-6),
                       what="camera rotation passed on")
            np.testing.assert_allclose(app.camera.camera_R, want, atol=1e-6)
    finally:
        v.sensors.pop(99, None)
