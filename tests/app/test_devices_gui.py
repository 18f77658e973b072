"""The "Devices" GUI of a serial sensor, in-process, on a real pseudo-terminal.

The test plays a Magellan/SpaceMouse on the pty master and answers the host's init commands
the way docs/devices.md describes: `vQ` -> the version string, `mQ` -> `m3`
(3D mode), every other command echoed. Truths: the status model of docs/devices.md (connecting -> ok,
a vanished port -> disconnected, reconnect when it returns) and docs/scene.md for the labels.
"""

from __future__ import annotations

import math

import numpy as np
import viser

import polling
from ptyline import FakeLine  # tests/sensors/ptyline.py

from cinegen_app import parse_raff
from cinegen_app.client import Client
from cinegen_app.scene.app import App, Source


DOC = """RAFF Serial
sensor 1 {{ translation 3 rotation 0 device gizmo }}
sensor 2 {{ port "{port}" translation 3 rotation 3 device magellan }}
robot arm {{
  link 1 {{ pred 0 parameters {{ theta 0 r 0 }} type revolute }}
  link 2 {{ pred 1 parameters {{ d 300 theta 90 r 0 }} type revolute }}
  frame 3 {{ pred 2 parameters {{ d 200 }} }}
  constraint {{ link 3 sensor ( 2 1 0 ) }}
}}
"""


def wait_until(pred, timeout=10.0, what="condition"):
    return polling.wait_until(pred, timeout, what, interval=0.02)


def test_device_status_in_the_gui_follows_connect_unplug_and_replug(tmp_path):
    """Truth: the fault handling of docs/devices.md: the sensor opens the symlinked pty, runs the init
    (status ok, model from the `v` reply: Magellan/SpaceMouse); closing the master makes the
    port vanish (status disconnected, with the error); a new pty at the same path reconnects.
    The "Devices" markdown, refreshed by the app at 2 Hz, shows each state; a client sees the
    documented labels; the frame dropdown and the gain sliders set the sensor's mapping
    (full-scale speed / full-scale counts: 400 counts for a Magellan)."""
    link = str(tmp_path / "magellan")
    line = FakeLine(link, "magellan")
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    app = App(server, [Source("serial", None, parse_raff(DOC.format(port=link)))], rate=200, watch=False)
    try:
        v = app.robots[0]
        sen = v.sensors[2]
        md = app.panels.devices.md[("arm", 2)]
        assert app.panels.devices.folder.visible
        wait_until(lambda: sen.status == "ok", what="sensor ok")
        wait_until(lambda: "**ok**" in md.content and "Magellan" in md.content, what="GUI shows ok + model")
        assert "packets" in md.content and "bad bytes 0" in md.content

        with Client.connect(f"http://127.0.0.1:{server.get_port()}") as cl:
            cl.wait_for_scene()
            want = {"sensor 2 frame", "sensor 2 translation gain", "sensor 2 rotation gain"}
            cl.wait_for(lambda: want <= set(cl.gui_labels()), what="device labels")
            cl.set_value("sensor 2 frame", "link")
            wait_until(lambda: sen.mapping.frame == "link", what="frame link")
            cl.set_value("sensor 2 translation gain", 100.0)  # mm/s at full scale
            wait_until(lambda: math.isclose(sen.mapping.translation_gain, 0.1 / 400.0), what="translation gain")
            cl.set_value("sensor 2 rotation gain", 90.0)  # deg/s at full scale
            wait_until(lambda: math.isclose(sen.mapping.rotation_gain, math.radians(90.0) / 400.0),
                       what="rotation gain")
            app.camera.camera_R = np.eye(3)
            cl.set_value("sensor 2 frame", "camera")
            wait_until(lambda: sen.mapping.frame == "camera", what="frame camera")
            np.testing.assert_allclose(sen.mapping.camera_R, np.eye(3))

        line.unplug()
        wait_until(lambda: "**disconnected**" in md.content, what="GUI shows disconnected")
        assert "last error" in md.content
        line = FakeLine(link, "magellan")
        wait_until(lambda: "**ok**" in md.content, timeout=15.0, what="GUI shows ok again")
        assert sen.connects >= 2
    finally:
        app.close()
        server.stop()
        line.unplug()
    assert not sen._thread  # closed with the app
