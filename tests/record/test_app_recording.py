"""The app's side of recording, in process: the engine's step listener, the Recording panel's
start / stop / error handling, and the ROS 2 format from the app.

Truths: the engine's own state (q, steps, errors), the OS error a full disk raises (ENOSPC),
and rosbags' reader for the ROS 2 bag (a second library).
"""

from __future__ import annotations

import errno
import io
import time

import numpy as np
import pytest
import viser

import polling
from cinegen_app import load_raff
from cinegen_app.engine import Engine
from cinegen_app.kinematics import Kinematics
from cinegen_app.record.reader import open_recording
from cinegen_app.rotations import matrix_to_quat_wxyz
from cinegen_app.scene.app import App, Source
from cinegen_app.sensors.gizmo import GizmoSensor

from .conftest import MINIDELTA


def _delta_engine():
    robot = next(iter(load_raff(MINIDELTA).robots.values()))
    eng = Engine(Kinematics(robot))
    gizmo = GizmoSensor(1, 3, 0)
    eng.attach(30, gizmo, 3, 0)
    return eng, gizmo


def _push(gizmo, T):
    gizmo.push_pose(T[:3, 3], matrix_to_quat_wxyz(T[:3, :3]))


def test_step_listener_sees_every_stored_step_and_nothing_when_idle():
    """on_step gets, after each solver step, the q the engine stored and the step's result, and the
    attachments with the target the reading set; a converged engine with no new input calls it
    no more; a listener that raises is counted as an engine error and q still moves."""
    eng, gizmo = _delta_engine()
    calls = []
    eng.on_step = lambda q, res, atts: calls.append((q, res, {n: a.target.copy() for n, a in atts.items()}))
    T = eng.poses()[30].copy()
    T[:3, 3] += [0.01, 0.0, -0.01]
    _push(gizmo, T)
    res = eng.tick()
    assert len(calls) == 1
    q, r, atts = calls[0]
    assert r is res
    np.testing.assert_array_equal(q, eng.q)
    np.testing.assert_array_equal(atts[30][:3, 3], T[:3, 3])
    for _ in range(200):
        if eng.tick() is None:
            break
    n = len(calls)
    assert eng.last_result.status == "converged"
    assert eng.tick() is None and len(calls) == n  # idle: no step, no call
    assert eng.stats.steps == n  # one call per step (no reset / set_joint during a step here)

    def broken(q, res, atts):
        raise RuntimeError("listener broke")
    eng.on_step = broken
    q0 = eng.q
    T[:3, 3] += [0.0, 0.01, 0.0]
    _push(gizmo, T)
    eng.tick()
    assert eng.stats.errors == 1 and "listener broke" in eng.stats.last_error
    assert not np.array_equal(eng.q, q0)


class _Disk(io.BytesIO):
    """A file in memory that fails like a full disk (ENOSPC) once `full` is set."""

    full = False

    def write(self, b) -> int:
        if self.full:
            raise OSError(errno.ENOSPC, "No space left on device")
        return super().write(b)


@pytest.fixture()
def app(tmp_path):
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    a = App(server, [Source("minidelta.raff", MINIDELTA, load_raff(MINIDELTA))], rate=500, watch=False,
            record_dir=str(tmp_path / "rec"))
    try:
        yield a
    finally:
        a.close()
        server.stop()


def _drive(app, dz: float) -> None:
    v = app.robots[0]
    T = v.engine.poses()[30].copy()
    T[:3, 3] += [0.0, 0.0, dz]
    v.constraints[30].gizmo_sensor.push_pose(T[:3, 3], matrix_to_quat_wxyz(T[:3, :3]))
    v.engine.wake()


def test_full_disk_unticks_record_and_teleoperation_goes_on(app):
    """A write error while recording: the Record checkbox unticks, the panel shows the OS error,
    the engine keeps solving new inputs; ticking Record again starts a new file."""
    panel = app.recording_panel
    disk = _Disk()
    app.recording.recorder.open_file = lambda p: disk
    assert panel.box.value is False
    panel.toggle(True)
    assert panel.box.value is True and app.recording.recording
    disk.full = True
    for k in range(100):
        _drive(app, -0.0005 * (k % 10))
        time.sleep(0.02)
        if not app.recording.recording:
            break
    polling.wait_until(lambda: panel.box.value is False, 10, "Record unticked")
    assert "No space left on device" in panel.md.content and "Recording error" in panel.md.content
    steps = app.robots[0].engine.stats.steps
    _drive(app, -0.01)
    polling.wait_until(lambda: app.robots[0].engine.stats.steps > steps, 5, "the engine still stepping")
    app.update_gui()  # a refresh keeps the error text
    assert "No space left on device" in panel.md.content
    app.recording.recorder.open_file = lambda p: open(p, "wb")
    panel.toggle(True)
    assert app.recording.recording and panel.box.value is True
    path = panel.stop()
    assert open_recording(path).robots["minidelta"].filename == "minidelta.raff"


def test_start_error_is_shown_and_record_stays_off(app, tmp_path):
    """A recording directory that cannot be created (a file is in the way): Record stays off, the
    panel says why."""
    blocker = tmp_path / "file"
    blocker.write_text("x")
    app.recording.directory = blocker / "sub"
    app.recording_panel.toggle(True)
    assert app.recording_panel.box.value is False and not app.recording.recording
    assert "Cannot record" in app.recording_panel.md.content and str(blocker) in app.recording_panel.md.content


def test_ros2_format_from_the_app(tmp_path):
    """record_format="ros2": a rosbag2 bag whose commanded JointState messages (read back with
    rosbags' AnyReader) are the engine's steps, the last one the engine's final q."""
    from rosbags.highlevel import AnyReader

    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    a = App(server, [Source("minidelta.raff", MINIDELTA, load_raff(MINIDELTA))], rate=500, watch=False,
            record_dir=str(tmp_path), record_format="ros2")
    try:
        bag = a.start_recording()
        for k in range(5):
            _drive(a, -0.002)
            time.sleep(0.05)
        eng = a.robots[0].engine
        polling.wait_until(lambda: eng.stats.idle, 5, "the engine idle")
        q_final = eng.q
        a.recording_panel.stop()
    finally:
        a.close()
        server.stop()
    assert (bag / "metadata.yaml").is_file()
    with AnyReader([bag]) as reader:
        conns = [c for c in reader.connections if c.topic == "/minidelta/joints/commanded"]
        assert conns and conns[0].msgtype == "sensor_msgs/msg/JointState"
        msgs = [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages(connections=conns)]
    assert len(msgs) > 3
    np.testing.assert_allclose(np.array(msgs[-1].position), q_final, atol=0)


def test_device_readings_constraint_events_and_reset_are_recorded(app):
    """While recording: a serial-style sensor's pushed reading lands on its sensor channel with the
    node it drives and the buttons held (its Buttons event), still reaching the engine; adding
    and removing a constraint and pressing "Reset to home" (a real websocket client) are events."""
    from types import SimpleNamespace

    from cinegen_app.client import Client
    from cinegen_app.sensors.base import Reading, Sensor

    v = app.robots[0]
    dev = Sensor(7, name="spaceball 7")
    v._observe(dev)
    v.engine.attach(30, dev, 3, 0)
    path = app.start_recording()
    dev.on_event(SimpleNamespace(pressed=frozenset({2})))
    dev.push(Reading(delta=np.array([0.001, 0.0, 0.0, 0.0, 0.0, 0.0]), frame="world"))
    polling.wait_until(lambda: dev.read() is None, 5, "the engine reading the device")
    v.add_constraint(15)
    v.remove_constraint(15)
    with Client.connect(f"http://127.0.0.1:{app.server.get_port()}") as cl:
        cl.wait_for_scene()
        cl.press("Reset to home")
        polling.wait_until(lambda: app.recording.recorder.status()["written"] > 0, 5, "messages written")
        time.sleep(0.5)  # the click reaches the server
    app.recording_panel.stop()
    rec = open_recording(path)
    (t, m), = rec.sensor("minidelta", "spaceball 7")
    assert m["node"] == 30 and m["buttons"] == [2] and m["delta"][:3] == [0.001, 0.0, 0.0]
    ev = [(e["kind"], e["detail"]) for _, e in rec.events]
    assert ("constraint_added", {"node": 15, "sensor": "gizmo"}) in ev
    assert ("constraint_removed", {"node": 15, "sensor": "gizmo"}) in ev
    assert any(k == "reset" for k, _ in ev)


def test_reload_while_recording(tmp_path):
    """A reload during a recording: a `reload` event naming the file, commanded samples from the
    rebuilt robot after it, the attachment still the text the recording started with."""
    import shutil

    from cinegen_app.record.recorder import robot_source_from_file

    for rel in robot_source_from_file(MINIDELTA).assets:  # the graphics files next to it
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(MINIDELTA.parent / rel, tmp_path / rel)
    robot_file = tmp_path / "minidelta.raff"
    original = MINIDELTA.read_text()
    robot_file.write_text(original)
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    a = App(server, [Source("minidelta.raff", robot_file, load_raff(robot_file))], rate=500, watch=False,
            record_dir=str(tmp_path / "rec"))
    try:
        path = a.start_recording()
        _drive(a, -0.003)
        polling.wait_until(lambda: a.robots[0].engine.stats.idle, 5, "the engine idle")
        robot_file.write_text(original + "\n// edited\n")
        assert a.reload()
        eng = a.robots[0].engine
        steps = eng.stats.steps
        _drive(a, -0.004)
        polling.wait_until(lambda: eng.stats.steps > steps and eng.stats.idle, 5, "the rebuilt engine stepped")
        q_final = a.robots[0].engine.q
        a.recording_panel.stop()
    finally:
        a.close()
        server.stop()
    rec = open_recording(path)
    (t_reload, ev), = [(t, e) for t, e in rec.events if e["kind"] == "reload"]
    assert ev["detail"] == {"file": "minidelta.raff", "robots": ["minidelta"]}
    s = rec.series("minidelta")
    assert (s.t > t_reload).sum() > 0
    np.testing.assert_array_equal(s.position[-1], q_final)
    assert rec.robots["minidelta"].text == original


def test_an_untick_waiting_for_its_callback_survives_a_refresh(app):
    """viser sets the checkbox to the client's value, then runs the callback in its thread pool;
    the panel's periodic refresh in between must not put the box back (the callback would then
    read it ticked and the recording would go on). Truth: the recorder's state."""
    panel = app.recording_panel
    panel.toggle(True)
    assert app.recording.recording and panel.box.value is True
    panel.box.value = False  # the client's untick, as viser applies it
    app.update_gui()  # a refresh before the callback runs
    panel.toggle(bool(panel.box.value))  # the callback, reading the box
    assert not app.recording.recording and panel.box.value is False
    assert panel.md.content.startswith("Last recording: ")
