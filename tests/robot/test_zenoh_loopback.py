"""RobotLink + ZenohDriver against `cinegen robot-sim` as a real process, on 127.0.0.1 with scouting off."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from polling import wait_until
from robot_helpers import PANDA, check_stream, panda

from cinegen_app.robot.drivers.zenoh_driver import ZenohDriver, ZenohLinkError, open_session
from cinegen_app.robot.link import LINK_LOST, LINK_OK, RobotLink
from cinegen_app.robot.messages import decode_json

ROOT = Path(__file__).resolve().parents[2]
LAT = 0.05


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def robot_sim(endpoint, initial_deg, *extra):
    env = dict(os.environ, PYTHONPATH=str(ROOT), NUMBA_NUM_THREADS="1")
    cmd = [sys.executable, "-m", "cinegen_app.cli", "robot-sim", str(PANDA), "--latency", str(LAT),
           "--initial=" + ",".join(f"{x:g}" for x in initial_deg), "--zenoh-listen", endpoint, *extra]
    return subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


class Recorder:
    """A third zenoh session recording every command message on the key."""

    def __init__(self, endpoint):
        self.session = open_session(connect=[endpoint])
        self.lock = threading.Lock()
        self.msgs = []
        self.sub = self.session.declare_subscriber("cinegen/panda/command", self._on)

    def _on(self, sample):
        m = decode_json(sample.payload.to_bytes())
        with self.lock:
            self.msgs.append(m)

    def commands(self, start=0):
        with self.lock:
            return [(m.stamp, m.position, m.velocity) for m in self.msgs[start:]]

    def count(self):
        with self.lock:
            return len(self.msgs)

    def close(self):
        self.sub.undeclare()
        self.session.close()


@pytest.fixture
def setup():
    _, kin, limits = panda()
    port = free_port()
    ep = f"tcp/127.0.0.1:{port}"
    q0_deg = np.array([10, -40, 5, -120, 0, 85, 30], float)
    procs = [robot_sim(ep, q0_deg)]
    events = []
    driver = ZenohDriver("panda", limits.names, limits.lower, limits.upper, connect=[ep])
    link = RobotLink(driver, limits, command_rate=100, on_event=lambda k, d: events.append((k, d)))
    link.start()
    rec = Recorder(ep)
    yield dict(limits=limits, ep=ep, q0=limits.from_gui(q0_deg), procs=procs, link=link, events=events,
               rec=rec, driver=driver)
    link.stop_and_close()
    rec.close()
    for p in procs:
        if p.poll() is None:
            p.kill()
        p.wait(timeout=10)


def kinds(events):
    return [k for k, _ in events]


def test_enable_off_holds_on_reaches_then_lost_and_back_without_jump(setup):
    s = setup
    link, limits, rec = s["link"], s["limits"], s["rec"]
    wait_until(lambda: link.link == LINK_OK, timeout=30, what="robot-sim state")
    np.testing.assert_allclose(link.initial_q(), s["q0"], atol=1e-9)
    target = s["q0"] + np.radians([15, 10, -10, 10, 20, -10, 25])
    link.set_target(target)
    time.sleep(0.5)  # Enable motion off: the measured robot stays
    np.testing.assert_allclose(link.driver.measured().position, s["q0"], atol=1e-9)
    n0 = rec.count()
    assert link.enable()
    wait_until(lambda: np.abs(link.driver.measured().position - target).max() < 1e-3, timeout=30,
               what="measured robot at the target")
    assert check_stream(rec.commands(n0), limits) > 50  # every recorded command obeys the limits

    link.set_target(s["q0"])  # Stop mid-motion: standstill within the limits, latched
    wait_until(lambda: np.abs(rec.commands()[-1][2]).max() > 0.2, timeout=10, what="moving fast")
    n_stop = rec.count()
    link.stop()
    wait_until(lambda: not rec.commands()[-1][2].any(), timeout=10, what="standstill")
    assert link.stopped and not link.enabled and "stopped" in kinds(s["events"])
    check_stream(rec.commands(n_stop - 1), limits)
    time.sleep(0.3)
    assert not np.allclose(link.driver.measured().position, s["q0"], atol=1e-3)  # it stopped short

    s["procs"][0].kill()  # robot-sim dies
    s["procs"][0].wait()
    wait_until(lambda: link.link == LINK_LOST, timeout=10, what="link lost")
    assert "link lost" in kinds(s["events"]) and not link.enabled
    time.sleep(0.3)
    n_lost = rec.count()
    time.sleep(0.5)
    assert rec.count() == n_lost  # nothing streamed while lost

    q1_deg = np.array([-20, 10, 0, -90, 10, 100, 0], float)
    s["procs"].append(robot_sim(s["ep"], q1_deg))
    wait_until(lambda: link.link == LINK_OK, timeout=30, what="link back")
    # the event is emitted just after the state changes, outside the link's lock
    wait_until(lambda: "link back" in kinds(s["events"]), timeout=5, what="the link back event")
    wait_until(lambda: rec.count() > n_lost + 5, timeout=10, what="commands after link back")
    q1 = limits.from_gui(q1_deg)
    first = rec.commands(n_lost)[0][1]
    # the first command after the link is back is the new measured pose, not the old command
    assert np.abs(first - q1).max() <= (limits.amax * 0.03 ** 2).max() + 1e-9
    check_stream(rec.commands(n_lost), limits)


def test_second_commander_is_detected(setup):
    s = setup
    other = ZenohDriver("panda", s["limits"].names, s["limits"].lower, s["limits"].upper, connect=[s["ep"]])
    other.start()
    try:
        wait_until(lambda: s["driver"].other_commanders == 1, timeout=10, what="second commander seen")
        assert "commander" in kinds(s["events"])
        assert s["link"].status().driver_info["other_commanders"] == 1
    finally:
        other.close()
    wait_until(lambda: s["driver"].other_commanders == 0, timeout=10, what="second commander gone")


def test_bad_state_messages_are_counted_and_ignored(setup):
    s = setup
    link = s["link"]
    wait_until(lambda: link.link == LINK_OK, timeout=30, what="robot-sim state")
    pub = s["rec"].session.declare_publisher("cinegen/panda/state")

    def put(payload):  # repeated until it arrives: the new publisher's route may take a moment
        pub.put(payload)
        return link.driver.last_bad

    assert "not JSON" in wait_until(lambda: put(b"{not json"), timeout=10, what="bad JSON counted")
    wrong = b'{"seq": 1, "stamp": 1.0, "name": ["elbow"], "position": [0], "velocity": [0]}'
    wait_until(lambda: "unknown joint name(s) ['elbow']" in put(wrong), timeout=10, what="unknown name counted")
    assert link.driver.bad_messages >= 2
    wait_until(lambda: "bad message" in kinds(s["events"]), timeout=5, what="bad message event")
    assert link.link == LINK_OK  # good states keep coming; nothing else changed
    pub.undeclare()


def test_bad_endpoint_and_busy_port_are_clear_errors():
    _, _, limits = panda()
    with pytest.raises(ZenohLinkError, match="cannot resolve host 'nosuchhost.invalid'"):
        ZenohDriver("panda", limits.names, limits.lower, limits.upper,
                    connect=["tcp/nosuchhost.invalid:7447"]).start()
    with pytest.raises(ZenohLinkError, match="port must be a number"):
        ZenohDriver("panda", limits.names, limits.lower, limits.upper, connect=["tcp/127.0.0.1"]).start()
    port = free_port()
    holder = open_session(listen=[f"tcp/127.0.0.1:{port}"])
    try:
        with pytest.raises(ZenohLinkError, match="Address already in use"):
            ZenohDriver("panda", limits.names, limits.lower, limits.upper,
                        listen=[f"tcp/127.0.0.1:{port}"]).start()
        p = robot_sim(f"tcp/127.0.0.1:{port}", [0, -45, 0, -135, 0, 90, 45])
        out, err = p.communicate(timeout=60)
        assert p.returncode != 0 and "Address already in use" in err
    finally:
        holder.close()


def test_ros2_format_end_to_end():
    """CDR sensor_msgs/msg/JointState both ways: the link connects and the robot follows."""
    from rosbags.typesys import Stores, get_typestore
    _, _, limits = panda()
    ep = f"tcp/127.0.0.1:{free_port()}"
    q0_deg = [0, -30, 0, -100, 0, 90, 0]
    proc = robot_sim(ep, q0_deg, "--zenoh-format", "ros2")
    link = RobotLink(ZenohDriver("panda", limits.names, limits.lower, limits.upper, connect=[ep], format="ros2"),
                     limits)
    session = open_session(connect=[ep])
    raw = []
    sub = session.declare_subscriber("cinegen/panda/command", lambda s: raw.append(s.payload.to_bytes()))
    try:
        link.start()
        wait_until(lambda: link.link == LINK_OK, timeout=30, what="ros2 state")
        np.testing.assert_allclose(link.initial_q(), limits.from_gui(q0_deg), atol=1e-9)
        target = limits.from_gui(q0_deg) + np.radians(3.0)
        link.set_target(target)
        assert link.enable()
        wait_until(lambda: np.abs(link.driver.measured().position - target).max() < 1e-3, timeout=20,
                   what="robot at the target")
        wait_until(lambda: raw, timeout=5, what="a command on the key")
        msg = get_typestore(Stores.ROS2_HUMBLE).deserialize_cdr(raw[-1], "sensor_msgs/msg/JointState")
        assert list(msg.name) == limits.names  # an independent CDR reader understands the command
    finally:
        link.stop_and_close()
        sub.undeclare()
        session.close()
        proc.kill()
        proc.wait(timeout=10)
