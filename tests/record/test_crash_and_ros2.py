"""A SIGKILLed recorder leaves a readable file; the ros2 format reads back with rosbags."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np

from cinegen_app.record.reader import open_recording
from cinegen_app.record.recorder import Recorder

from .conftest import MINIDELTA, ROOT, scripted_session

WRITER = textwrap.dedent("""
    import math, sys, time
    from cinegen_app.record.recorder import Recorder, robot_source_from_file
    rec = Recorder(flush_interval=0.05)
    path = rec.start(sys.argv[1], {"minidelta": robot_source_from_file(sys.argv[2])}, fmt=sys.argv[3])
    print("path", path, flush=True)
    k = 0
    while True:
        rec.joints("minidelta", "commanded", 1000.0 + k * 0.001, ["a", "b"], [k * 1e-3, math.sin(k)])
        k += 1
        if k % 50 == 0:
            print("flushed", rec.status()["flushed"], flush=True)
            time.sleep(0.005)
""")


def _run_and_kill(tmp_path, fmt: str, at_least: int = 1500):
    env = dict(os.environ, PYTHONPATH=str(ROOT), NUMBA_NUM_THREADS="1")
    p = subprocess.Popen([sys.executable, "-c", WRITER, str(tmp_path), str(MINIDELTA), fmt],
                         stdout=subprocess.PIPE, text=True, env=env)
    try:
        path = None
        flushed = 0
        deadline = time.monotonic() + 60
        for line in p.stdout:
            word, value = line.split(" ", 1)
            if word == "path":
                path = value.strip()
            elif int(value) >= at_least:
                flushed = int(value)
                break
            assert time.monotonic() < deadline, "the writer subprocess does not flush"
        p.send_signal(signal.SIGKILL)
        p.wait(10)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    return path, flushed


def _check_values(series, flushed):
    assert len(series) >= flushed
    k = np.arange(len(series))
    np.testing.assert_allclose(series.t, 1000.0 + k * 0.001, atol=1e-6)
    np.testing.assert_array_equal(series.position[:, 0], k * 1e-3)
    np.testing.assert_array_equal(series.position[:, 1], np.sin(k))


def test_sigkill_leaves_a_readable_file(tmp_path):
    path, flushed = _run_and_kill(tmp_path, "json")
    rec = open_recording(path)
    assert rec.truncated  # no footer: the process never finished the file
    _check_values(rec.series("minidelta"), flushed)
    assert "RAFF MiniDelta" in rec.robots["minidelta"].text
    # the mcap package's non-seeking stream reader also reads it up to the cut (in file order:
    # log_time_order=True would sort everything first and meet the cut before yielding)
    from mcap.reader import NonSeekingReader
    n = 0
    with open(path, "rb") as f:
        try:
            for _schema, _ch, _msg in NonSeekingReader(f).iter_messages(log_time_order=False):
                n += 1
        except Exception:
            pass  # the cut-off end
    assert n >= flushed


def test_sigkill_ros2_format(tmp_path):
    path, flushed = _run_and_kill(tmp_path, "ros2")
    rec = open_recording(path)
    _check_values(rec.series("minidelta"), flushed)


def test_ros2_bag_reads_back_with_rosbags(tmp_path, minidelta_source):
    from rosbags.highlevel import AnyReader
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    rec = Recorder()
    path = rec.start(tmp_path, {"minidelta": minidelta_source}, fmt="ros2")
    sent = scripted_session(rec)
    rec.stop()
    assert path.is_dir() and (path / "metadata.yaml").is_file()
    with Reader(path) as r:
        topics = {c.topic: (c.msgtype, c.msgcount) for c in r.connections}
        assert r.message_count == sum(n for _, n in topics.values())
    assert topics["/minidelta/joints/commanded"] == ("sensor_msgs/msg/JointState", len(sent["t"]))
    assert topics["/minidelta/joints/measured"] == ("sensor_msgs/msg/JointState", len(sent["measured"]))
    assert topics["/minidelta/robot_description"] == ("std_msgs/msg/String", 1)
    q, stamps = [], []
    with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as ar:
        conns = [c for c in ar.connections if c.topic == "/minidelta/joints/commanded"]
        for c, t, raw in ar.messages(connections=conns):
            m = ar.deserialize(raw, c.msgtype)
            assert list(m.name) == sent["names"]
            q.append(m.position.copy())
            stamps.append(m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec)
        ev = [c for c in ar.connections if c.topic == "/events"]
        kinds = [json.loads(ar.deserialize(raw, c.msgtype).data)["kind"] for c, _, raw in ar.messages(connections=ev)]
        desc = [c for c in ar.connections if c.topic == "/minidelta/robot_description"]
        text = [ar.deserialize(raw, c.msgtype).data for c, _, raw in ar.messages(connections=desc)]
    np.testing.assert_array_equal(np.array(q), sent["q"])
    assert np.all(np.diff(stamps) > 0)
    assert kinds == ["enable", "stop"] and text == [minidelta_source.text]
    ours = open_recording(path)  # our reader opens the bag directory too
    assert ours.fmt == "ros2"
    np.testing.assert_array_equal(ours.series("minidelta").position, sent["q"])
