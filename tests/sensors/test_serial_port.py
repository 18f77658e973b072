"""SerialDeviceSensor end to end through real pseudo-terminals: the sensor opens a symlink to
a pty slave like a real port; the test plays the device on the master with the test encoder
(tests/sensors/encoders.py, from docs/serial-devices-protocol.md) and answers the init commands.
Truths: the velocity law of mapping.py computed here by hand, the fault handling of that page
(§5: unplug -> reconnect, silent cable -> heartbeat, reset -> re-init)."""

from __future__ import annotations

import dataclasses
import os
import re
import time
import tty

import numpy as np
import pytest

from cinegen_app.sensors.mapping import DeviceMapping
from cinegen_app.sensors.protocols import DeviceOptions
from cinegen_app.sensors.serial_port import SerialDeviceSensor, Timing, is_pty

import encoders as enc  # tests/sensors/encoders.py (on sys.path: pyproject.toml pythonpath)
from ptyline import FakeLine  # tests/sensors/ptyline.py

FAST_TIMING = Timing(retry_initial=0.05, retry_max=0.2, reply_timeout=0.2, reset_timeout=0.5,
                     heartbeat_interval=0.3, heartbeat_timeout=0.3)
FAST = dict(timing=FAST_TIMING, options=DeviceOptions(beep=False))


def wait_for(pred, timeout=3.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if pred():
            return True
        time.sleep(0.01)
    return pred()


def collect_delta(sensor, timeout=2.0, settle=0.15):
    """Sum of the sensor's deltas until some arrived and none came for `settle` s."""
    total, got, last = np.zeros(6), False, time.monotonic()
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        r = sensor.read()
        if r is not None and r.delta is not None:
            total += r.delta
            got, last = True, time.monotonic()
        elif got and time.monotonic() - last > settle:
            break
        time.sleep(0.01)
    return total if got else None


@pytest.fixture
def cleanup():
    items = []
    yield items
    for x in items:
        if isinstance(x, SerialDeviceSensor):
            x.close()
        else:
            try:
                x.unplug()
            except OSError:
                pass


def test_spaceball_motion_unplug_replug(tmp_path, cleanup):
    """A D packet (period 800 ticks = 0.05 s) moves by gain*counts*0.05 with device (x,y,z)
    -> world (x, -z, y); unplugging reports "disconnected" within 2 s; a new pty at the same
    path is found again and motion flows, without recreating the sensor; close() joins < 1 s."""
    link = tmp_path / "spaceball"
    line = FakeLine(link, "spaceball")
    cleanup.append(line)
    assert is_pty(str(link))
    mapping = DeviceMapping("spaceball", translation_gain=1e-4, rotation_gain=1e-3, deadband=0)
    s = SerialDeviceSensor(1, str(link), "spaceball", mapping=mapping, **FAST)
    cleanup.append(s)
    s.start()
    assert wait_for(lambda: s.status == "ok"), s.status
    assert s.model == "Spaceball 2003B"
    assert b"MSSV" in line.commands and b"@" in line.commands
    s.read()
    expected = np.array([1e-4 * 1000 * 0.05, -1e-4 * (-500) * 0.05, 1e-4 * 0 * 0.05,
                         0.0, -1e-3 * 200 * 0.05, 0.0])
    line.write(enc.sb_d((1000, 0, -500), (0, 0, 200), 800))
    np.testing.assert_allclose(collect_delta(s), expected, atol=1e-12)

    line.unplug()
    t0 = time.monotonic()
    assert wait_for(lambda: s.status == "disconnected", 2.0)
    assert time.monotonic() - t0 < 2.0

    time.sleep(0.3)  # a few failed retries while the port is gone
    line2 = FakeLine(link, "spaceball")
    cleanup.append(line2)
    assert wait_for(lambda: s.status == "ok", 3.0)
    assert s.connects == 2
    s.read()
    line2.write(enc.sb_d((1000, 0, -500), (0, 0, 200), 800))
    np.testing.assert_allclose(collect_delta(s), expected, atol=1e-12)

    t0 = time.monotonic()
    s.close()
    assert time.monotonic() - t0 < 1.0 and s._thread is None


def test_spaceball_reset_mid_packet_reinitialises(tmp_path, cleanup):
    """§5: a reset greeting in the middle of a packet -> the damaged packet is dropped, init
    (data enable MSSV) is sent again, and the next packet decodes."""
    link = tmp_path / "sb"
    line = FakeLine(link, "spaceball")
    cleanup.append(line)
    s = SerialDeviceSensor(2, str(link), "spaceball",
                           mapping=DeviceMapping("spaceball", translation_gain=1e-4, deadband=0), **FAST)
    cleanup.append(s)
    s.start()
    assert wait_for(lambda: s.status == "ok")
    n_enable, n_reset = line.commands.count(b"MSSV"), line.commands.count(b"@")
    line.write(enc.sb_d((1, 2, 3), (4, 5, 6), 800)[:7] + enc.sb_reset("watchdog", "2.13"))
    assert wait_for(lambda: line.commands.count(b"MSSV") > n_enable and s.status == "ok", 2.0)
    assert line.commands.count(b"@") == n_reset  # the device already reset itself
    s.read()
    line.write(enc.sb_d((2000, 0, 0), (0, 0, 0), 400))
    np.testing.assert_allclose(collect_delta(s)[:3], [1e-4 * 2000 * 0.025, 0, 0], atol=1e-12)
    assert s.bad_packets >= 1


def test_magellan_motion_heartbeat_and_replug(tmp_path, cleanup):
    """Magellan: first packet after connect uses default_dt (0.04 s), Z flipped (§2.7);
    a silent device is detected by the `mQ` heartbeat (§5) and found again when it answers;
    then unplug and replug at the same path."""
    link = tmp_path / "magellan"
    line = FakeLine(link, "magellan")
    cleanup.append(line)
    mapping = DeviceMapping("magellan", translation_gain=1e-3, rotation_gain=1e-2, deadband=0,
                            default_dt=0.04)
    s = SerialDeviceSensor(3, str(link), "magellan", mapping=mapping, **FAST)
    cleanup.append(s)
    s.start()
    assert wait_for(lambda: s.status == "ok"), s.status
    assert s.model == "Magellan/SpaceMouse" and s.heartbeat_supported
    for cmd in (b"vQ", b"m3", b"c3B", b"pAA", b"q00", b"nH", b"z"):
        assert cmd in line.commands
    # device (100, 0, 0 | 0, 0, 50) -> z flip -> (100, 0, 0 | 0, 0, -50) -> world
    expected = np.array([1e-3 * 100 * 0.04, 0, 0, 0, 1e-2 * 50 * 0.04, 0])
    s.read()
    line.write(enc.mg_d([100, 0, 0, 0, 0, 50]))
    np.testing.assert_allclose(collect_delta(s), expected, atol=1e-12)

    line.silent = True
    assert wait_for(lambda: s.status == "disconnected", 2.0)
    assert b"mQ" in line.commands
    line.silent = False
    assert wait_for(lambda: s.status == "ok", 3.0)

    line.unplug()
    assert wait_for(lambda: s.status == "disconnected", 2.0)
    line2 = FakeLine(link, "magellan")
    cleanup.append(line2)
    assert wait_for(lambda: s.status == "ok", 3.0)
    s.read()
    line2.write(enc.mg_dc([100, 0, 0, 0, 0, 50]))  # compressed format, same meaning
    np.testing.assert_allclose(collect_delta(s), expected, atol=1e-12)


def test_missing_port_stays_disconnected_and_close_is_prompt(tmp_path):
    """A port that does not exist: no exception, status "disconnected", close() < 1 s."""
    s = SerialDeviceSensor(4, str(tmp_path / "nothing"), "magellan", **FAST)
    s.start()
    time.sleep(0.3)
    assert s.status == "disconnected" and s.last_error == "port not found"
    t0 = time.monotonic()
    s.close()
    assert time.monotonic() - t0 < 1.0


def test_engine_attach_moves_the_target(tmp_path, cleanup):
    """Through Engine.attach (its public API): a D packet moves the node's target by the
    mapped increment (world frame: p' = p + dp, R' = Exp(rw) R; rotation from scipy),
    and button 1 ("rezero" by default) snaps the target back onto the node's pose."""
    from scipy.spatial.transform import Rotation

    from cinegen_app.engine import Engine
    from cinegen_app.kinematics.tree import Kinematics
    from cinegen_app.model import Frame, Link, Robot

    robot = Robot(name="arm", links={1: Link(1, 0, "revolute"), 2: Link(2, 1, "revolute", d=0.3),
                                     3: Link(3, 2, "revolute", d=0.25)},
                  frames={4: Frame(4, 3, d=0.2)})
    engine = Engine(Kinematics(robot))
    link = tmp_path / "sb"
    line = FakeLine(link, "spaceball")
    cleanup.append(line)
    s = SerialDeviceSensor(5, str(link), "spaceball",
                           mapping=DeviceMapping("spaceball", translation_gain=1e-4, rotation_gain=1e-3,
                                                 deadband=0), **FAST)
    cleanup.append(s)
    s.start()
    assert wait_for(lambda: s.status == "ok")
    engine.attach(4, s, translation=3, rotation=3)
    engine.tick()
    T0 = engine.target(4)
    line.write(enc.sb_d((1000, 0, -500), (0, 0, 200), 800))
    dp = np.array([1e-4 * 1000 * 0.05, 1e-4 * 500 * 0.05, 0.0])
    rw = np.array([0.0, -1e-3 * 200 * 0.05, 0.0])

    def moved():
        engine.tick()
        return np.allclose(engine.target(4)[:3, 3] - T0[:3, 3], dp, atol=1e-12)

    assert wait_for(moved, 2.0), engine.target(4)[:3, 3] - T0[:3, 3]
    np.testing.assert_allclose(engine.target(4)[:3, :3], Rotation.from_rotvec(rw).as_matrix() @ T0[:3, :3],
                               atol=1e-12)
    engine.tick()
    assert not np.allclose(engine.target(4), engine.poses()[4], atol=1e-9)  # y-rotation: unreachable
    line.write(enc.sb_k_2003([1]) + enc.sb_k_2003([]))

    def rezeroed():
        engine.tick()
        return np.allclose(engine.target(4), engine.poses()[4], atol=1e-9)

    assert wait_for(rezeroed, 2.0)


def test_close_joins_promptly_while_writes_block_on_a_stuck_xoff(tmp_path, cleanup):
    """§5 stuck XOFF: writes block, so they have a timeout. The device sends XOFF as soon
    as the port is open and never answers, so every init write blocks for write_timeout.
    close() must still join the reader thread within ~1 s and close the port (rather than go
    on sending the rest of the init sequence, one blocked write after another)."""
    link = tmp_path / "sb"
    master, slave = os.openpty()
    tty.setraw(slave)
    os.symlink(os.ttyname(slave), link)
    try:
        s = SerialDeviceSensor(6, str(link), "spaceball", options=DeviceOptions(beep=False),
                               timing=dataclasses.replace(FAST_TIMING, reply_timeout=0.5, reset_timeout=3.0,
                                                          write_timeout=0.5))
        cleanup.append(s)
        s.start()
        assert wait_for(lambda: s.status == "connecting", 2.0), s.status
        os.write(master, b"\x13")  # XOFF: the slave's output stops (IXON is on for a Spaceball)
        time.sleep(0.7)  # the init is now blocked in a write or waiting for the `@` reply
        thread = s._thread
        t0 = time.monotonic()
        s.close()
        assert time.monotonic() - t0 < 1.2
        assert not thread.is_alive()
        assert s._ser is None  # the port was closed
    finally:
        os.close(master)
        os.close(slave)


def test_reader_thread_survives_an_unexpected_exception(tmp_path, cleanup, caplog):
    """'The engine never dies' holds for the serial reader too: an unexpected exception while
    handling a packet (here the mapping raises once) is logged, the port is reopened with
    back-off and the device keeps driving the target."""
    link = tmp_path / "sb"
    line = FakeLine(link, "spaceball")
    cleanup.append(line)
    mapping = DeviceMapping("spaceball", translation_gain=1e-4, rotation_gain=1e-3, deadband=0)
    s = SerialDeviceSensor(7, str(link), "spaceball", mapping=mapping, **FAST)
    cleanup.append(s)
    s.start()
    assert wait_for(lambda: s.status == "ok"), s.status
    real = mapping.process
    calls = {"n": 0}

    def flaky(ev):
        calls["n"] += 1
        if calls["n"] == 1:
            raise RuntimeError("boom")
        return real(ev)

    mapping.process = flaky
    line.write(enc.sb_d((1000, 0, 0), (0, 0, 0), 800))
    assert wait_for(lambda: calls["n"] >= 1, 2.0)
    assert wait_for(lambda: s.connects == 2 and s.status == "ok", 3.0), (s.status, s.connects)
    assert s._thread.is_alive()
    assert "boom" in caplog.text
    s.read()
    line.write(enc.sb_d((1000, 0, 0), (0, 0, 0), 800))
    np.testing.assert_allclose(collect_delta(s)[:3], [1e-4 * 1000 * 0.05, 0, 0], atol=1e-12)


def test_bad_input_is_logged_with_device_port_and_byte_offset(tmp_path, cleanup, caplog):
    """Truth: the project's rule (a bad serial input names the device and the byte offset): garbage after
    a good connection is skipped, the sensor keeps running, and the log line and `last_problem`
    name the device, the port and the offset of the bad byte in the stream since connect."""
    import logging

    from cinegen_app.scene.panels.formatting import device_markdown

    link = tmp_path / "spaceball"
    line = FakeLine(link, "spaceball")
    cleanup.append(line)
    s = SerialDeviceSensor(3, str(link), "spaceball", **FAST)
    cleanup.append(s)
    s.start()
    assert wait_for(lambda: s.status == "ok"), s.status
    before = s.decoder.offset
    with caplog.at_level(logging.WARNING, logger="cinegen_app.sensors.serial_port"):
        line.write(b"\x07")
        assert wait_for(lambda: s.last_problem is not None)
    m = re.fullmatch(r"stray byte 0x07 between packets at byte offset (\d+) \(since connect\)", s.last_problem)
    assert m and int(m.group(1)) >= before, s.last_problem  # heartbeat echoes may come in between
    assert any(str(link) in r.getMessage() and f"byte offset {m.group(1)}" in r.getMessage()
               for r in caplog.records)
    assert "last bad input" in device_markdown("sensor 3", s.info())
    s.read()
    line.write(enc.sb_d((1000, 0, 0), (0, 0, 0), 800))  # still decoding after the garbage
    assert collect_delta(s)[0] > 0
