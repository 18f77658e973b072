"""`cinegen robot-sim` over Zenoh: effort, temperature and ack arrive; the latency reads the round trip."""

from __future__ import annotations

import re

import numpy as np
import pytest
from polling import wait_until
from robot_helpers import panda
from test_zenoh_loopback import free_port, robot_sim

from cinegen_app.robot.drivers.zenoh_driver import ZenohDriver, open_session
from cinegen_app.robot.link import LINK_OK, RobotLink
from cinegen_app.robot.sim_model import gravity_load
from cinegen_app.scene.panels.robot_panel import status_markdown


def _link(ep, limits, fmt="json"):
    link = RobotLink(ZenohDriver("panda", limits.names, limits.lower, limits.upper, connect=[ep], format=fmt),
                     limits)
    link.start()
    return link


@pytest.mark.parametrize("fmt", ["json", "ros2"])
def test_robot_sim_telemetry_and_latency(fmt):
    _, kin, limits = panda()
    ep = f"tcp/127.0.0.1:{free_port()}"
    q0_deg = [0, -45, 0, -135, 0, 90, 45]
    # robot-sim's --latency is one way; the round trip is twice it (plus up to a tick each way)
    proc = robot_sim(ep, q0_deg, "--zenoh-format", fmt, "--thermal-time", "0.5", "--latency", "0.15")
    link = _link(ep, limits, fmt)
    try:
        wait_until(lambda: link.link == LINK_OK, timeout=30, what="robot-sim state")
        m = wait_until(lambda: (lambda s: s if s.temperature is not None and s.temperature.max() > 40 else None)(
            link.driver.measured()), timeout=20, what="a warm joint")
        # the effort is the gravity load at the measured pose (standing still), the hot joint the loaded one
        np.testing.assert_allclose(m.effort, gravity_load(kin)(m.position), atol=0.05)
        assert int(np.argmax(m.temperature)) == int(np.argmax(np.abs(m.effort)))
        if fmt == "json":
            lat = wait_until(lambda: (lambda L: L if L and L["samples"] >= 50 else None)(link.status().latency),
                             timeout=20, what="round trips")
            assert lat["median"] == pytest.approx(0.3, rel=0.2)
            text = status_markdown(link.status(), limits)
            n = int(re.search(r"latency (\d+) ms", text).group(1))
            assert 240 <= n <= 360
        else:  # ROS 2 commands carry no seq: no ack, so no round trip
            assert link.status().latency is None
            assert "latency unknown" in status_markdown(link.status(), limits)
    finally:
        link.close()
        proc.kill()
        proc.wait(timeout=10)


def test_malformed_telemetry_is_counted_and_ignored():
    _, _, limits = panda()
    ep = f"tcp/127.0.0.1:{free_port()}"
    proc = robot_sim(ep, [0, -45, 0, -135, 0, 90, 45])
    link = _link(ep, limits)
    session = open_session(connect=[ep])
    try:
        wait_until(lambda: link.link == LINK_OK, timeout=30, what="robot-sim state")
        pub = session.declare_publisher("cinegen/panda/state")
        names = ", ".join(f'"{n}"' for n in limits.names)
        bad = ('{"seq": 1, "stamp": 1.0, "name": [%s], "position": [0, -0.7, 0, -2.3, 0, 1.5, 0.7], '
               '"velocity": [0, 0, 0, 0, 0, 0, 0], "temperature": [1, 2]}' % names).encode()

        def put():
            pub.put(bad)
            return link.driver.last_bad

        assert "field 'temperature' has 2 values for 7 names" in wait_until(put, timeout=10, what="bad counted")
        assert link.link == LINK_OK and link.driver.measured().temperature.shape == (7,)
        pub.undeclare()
    finally:
        link.close()
        session.close()
        proc.kill()
        proc.wait(timeout=10)
