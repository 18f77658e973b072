"""The Recorder writes every channel; the mcap library's own reader gets the values back."""

from __future__ import annotations

import errno
import json
import math
import os
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

from cinegen_app.record import channels as C
from cinegen_app.record.reader import open_recording
from cinegen_app.record.recorder import RecordError, Recorder

from .conftest import scripted_session


def test_session_read_back_with_the_mcap_reader(tmp_path, minidelta_source):
    rec = Recorder()
    path = rec.start(tmp_path, {"minidelta": minidelta_source})
    assert path.name.startswith("cinegen-") and path.name.endswith("-minidelta.mcap")
    sent = scripted_session(rec)
    assert rec.stop() == path
    st = rec.status()
    assert st["state"] == "idle" and st["dropped"] == 0 and st["rejected"] == 0 and st["error"] is None

    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        topics = {ch.topic: ch for ch in summary.channels.values()}
        assert set(topics) == {"/minidelta/joints/commanded", "/minidelta/joints/measured",
                               "/minidelta/targets", "/minidelta/sensors/gizmo30", "/minidelta/solver",
                               "/events"}
        for ch in topics.values():
            assert ch.message_encoding == "json"
            assert summary.schemas[ch.schema_id].encoding == "jsonschema"
            json.loads(summary.schemas[ch.schema_id].data)  # a valid JSON Schema document
        counts = {topics_by_id: n for topics_by_id, n in summary.statistics.channel_message_counts.items()}
        by_topic = {summary.channels[cid].topic: n for cid, n in counts.items()}
        assert by_topic["/minidelta/joints/commanded"] == len(sent["t"])
        assert by_topic["/minidelta/joints/measured"] == len(sent["measured"])
        assert by_topic["/events"] == 2
        q, t_log, stamps = [], [], []
        for schema, channel, message in reader.iter_messages(topics=["/minidelta/joints/commanded"],
                                                             log_time_order=False):
            m = json.loads(message.data)
            assert m["name"] == sent["names"]
            q.append(m["position"])
            t_log.append(message.log_time)
            stamps.append(m["header"]["stamp"]["sec"] + 1e-9 * m["header"]["stamp"]["nsec"])
        np.testing.assert_allclose(np.array(q), sent["q"], rtol=0, atol=1e-15)
        assert np.all(np.diff(t_log) > 0)  # monotonic, in the order written
        np.testing.assert_allclose(stamps, sent["t"], atol=1e-6)
        att = {a.name: a.data for a in reader.iter_attachments()}
    assert att["robots/minidelta/minidelta.raff"].decode() == minidelta_source.text
    assert "robots/minidelta/meshes/bras.nff" in att


def test_our_reader_agrees(tmp_path, minidelta_source):
    rec = Recorder()
    path = rec.start(tmp_path, {"minidelta": minidelta_source})
    sent = scripted_session(rec)
    rec.stop()
    r = open_recording(path)
    assert not r.truncated
    s = r.series("minidelta")
    np.testing.assert_array_equal(s.position, sent["q"])
    np.testing.assert_array_equal(s.velocity, sent["v"])
    np.testing.assert_allclose(s.t, sent["t"], atol=1e-6)
    assert [e[1]["kind"] for e in r.events] == ["enable", "stop"]
    tg = r.targets("minidelta")
    assert len(tg) == 40 and tg[0][1]["targets"][0]["node"] == 30
    T = C.pose_matrix(tg[1][1]["targets"][0]["pose"])
    np.testing.assert_allclose(T[:3, 3], [0.01 * math.cos(0.1), 0.01 * math.sin(0.1), -0.2], atol=1e-15)
    assert r.solver("minidelta")[0][1]["sigma_min"] == 0.2
    assert r.robots["minidelta"].joint_kinds["joint1"] == "revolute"
    doc = r.load_document("minidelta")  # rebuilt from the attachment, graphics files included
    robot = doc.robots["minidelta"]
    assert robot.links[1].filenames and robot.links[1].filenames[0].is_file()


def test_bad_samples_are_rejected_not_raised(tmp_path, minidelta_source):
    rec = Recorder()
    rec.start(tmp_path, {"minidelta": minidelta_source})
    assert rec.joints("minidelta", "commanded", float("nan"), ["a"], [0.0]) is False
    assert rec.joints("minidelta", "sideways", 1.0, ["a"], [0.0]) is False
    assert rec.joints("minidelta", "commanded", 1.0, ["a", "b"], [0.0]) is True  # checked by the writer
    assert rec.joints("minidelta", "commanded", 1.1, ["a"], [float("inf")]) is True  # JSON null
    path = rec.stop()
    st = rec.status()
    assert st["rejected"] == 3 and "2 names, 1 positions" in st["last_rejected"]
    r = open_recording(path)
    assert r.counts["/minidelta/joints/commanded"] == 1 and np.isnan(r.series("minidelta").position[0, 0])


def test_full_queue_drops_and_counts(tmp_path, minidelta_source):
    import threading

    gate = threading.Event()

    class SlowFile:  # a writer stuck on a slow disk until the gate opens
        def __init__(self, path):
            self.f = open(path, "wb")
            self.started = False

        def write(self, b):
            if self.started:
                gate.wait(5)
            return self.f.write(b)

        def tell(self):
            return self.f.tell()

        def flush(self):
            self.f.flush()

        def close(self):
            self.f.close()

    holder = {}

    def opener(p):
        holder["f"] = SlowFile(p)
        return holder["f"]

    rec = Recorder(queue_size=10, flush_interval=0.01, open_file=opener)
    rec.start(tmp_path, {"minidelta": minidelta_source})
    holder["f"].started = True
    accepted = sum(rec.joints("minidelta", "commanded", 1.0 + k, ["a"], [0.0]) for k in range(200))
    dropped = rec.status()["dropped"]
    assert dropped > 0 and accepted + dropped == 200
    gate.set()
    path = rec.stop()
    assert open_recording(path).counts["/minidelta/joints/commanded"] == accepted


def test_write_error_stops_recording_and_reports(tmp_path, minidelta_source):
    errors = []

    class FullDisk:
        def __init__(self, path):
            self.f = open(path, "wb")
            self.full = False

        def write(self, b):
            if self.full:
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
            return self.f.write(b)

        def tell(self):
            return self.f.tell()

        def flush(self):
            self.f.flush()

        def close(self):
            self.f.close()

    holder = {}

    def opener(p):
        holder["f"] = FullDisk(p)
        return holder["f"]

    rec = Recorder(flush_interval=0.01, on_error=errors.append, open_file=opener)
    path = rec.start(tmp_path, {"minidelta": minidelta_source})
    holder["f"].full = True
    import time
    deadline = time.monotonic() + 10
    k = 0
    while rec.status()["state"] != "error" and time.monotonic() < deadline:
        rec.joints("minidelta", "commanded", 1.0 + k * 1e-3, ["a"], [0.1])  # never raises
        k += 1
        time.sleep(0.001)
    st = rec.status()
    assert st["state"] == "error" and "No space left on device" in st["error"]
    assert len(errors) == 1 and errors[0] == st["error"]
    assert rec.joints("minidelta", "commanded", 2.0, ["a"], [0.1]) is False  # ignored, no raise
    assert rec.stop() == path and rec.status()["state"] == "error"
    # a new recording can start after the error
    holder.clear()
    rec2 = Recorder()
    p2 = rec2.start(tmp_path, {"minidelta": minidelta_source})
    rec2.joints("minidelta", "commanded", 1.0, ["a"], [0.1])
    assert rec2.stop() == p2 and p2 != path


def test_start_errors_are_clear(tmp_path, minidelta_source):
    rec = Recorder()
    with pytest.raises(RecordError, match="format"):
        rec.start(tmp_path, {"minidelta": minidelta_source}, fmt="bag")
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(RecordError, match="cannot create the recording directory"):
        rec.start(blocker / "sub", {"minidelta": minidelta_source})
    p = rec.start(tmp_path, {"minidelta": minidelta_source})
    with pytest.raises(RecordError, match="already recording"):
        rec.start(tmp_path, {"minidelta": minidelta_source})
    rec.stop()
    p2 = rec.start(tmp_path, {"minidelta": minidelta_source})  # same second: a free name
    rec.stop()
    assert p2 != p and p2.exists()


def test_read_only_directory(tmp_path, minidelta_source):
    """An existing directory where no file can be created: a read-only one, or for root (who
    ignores permissions) /proc, where the kernel refuses new files to everyone."""
    if os.geteuid() == 0:
        ro = Path("/proc")
    else:
        ro = tmp_path / "ro"
        ro.mkdir()
        ro.chmod(0o500)
    try:
        with pytest.raises(RecordError, match="cannot write a recording"):
            Recorder().start(ro, {"minidelta": minidelta_source})
    finally:
        if ro != Path("/proc"):
            ro.chmod(0o700)


def test_cut_anywhere_reads_a_prefix(tmp_path, minidelta_source):
    rec = Recorder(chunk_size=2048)  # many small chunks
    path = rec.start(tmp_path, {"minidelta": minidelta_source})
    sent = scripted_session(rec, n=600)
    rec.stop()
    data = path.read_bytes()
    seen = []
    for frac in (0.3, 0.55, 0.8, 0.97):
        cut = tmp_path / f"cut{frac}.mcap"
        cut.write_bytes(data[: int(len(data) * frac)])
        r = open_recording(cut)
        assert r.truncated and r.robots["minidelta"].text == minidelta_source.text
        s = r.series("minidelta")
        n = len(s) if s is not None else 0
        if n:
            np.testing.assert_array_equal(s.position, sent["q"][:n])  # a prefix, exact
        seen.append(n)
    # more file, more samples; at 97 % only the summary is cut: every sample is there
    assert seen == sorted(seen) and 0 < seen[0] < len(sent["t"]) and seen[-1] == len(sent["t"])


def test_not_a_recording(tmp_path):
    from cinegen_app.record.reader import RecordingError

    bad = tmp_path / "x.mcap"
    bad.write_bytes(b"\x89PNG not mcap")
    with pytest.raises(RecordingError, match="x.mcap"):
        open_recording(bad)
    with pytest.raises(RecordingError, match="No such file"):
        open_recording(tmp_path / "missing.mcap")


def test_adapters_from_real_solver_and_reading(tmp_path, minidelta_source):
    from cinegen_app.kinematics.solver import Solver
    from cinegen_app.kinematics.tree import Kinematics
    from cinegen_app.raff.parser import load_raff
    from cinegen_app.record.recorder import reading_data, solver_data
    from cinegen_app.sensors.base import Reading

    from .conftest import MINIDELTA

    kin = Kinematics(load_raff(MINIDELTA).robots["minidelta"])
    q = kin.home()
    goal = kin.forward(q)[30][:3, 3] + [0.01, 0.0, 0.0]
    res = Solver(kin).step(q, {30: goal})
    d = solver_data(res)
    assert d["status"] == res.status and d["sigma_min"] == float(np.min(res.singular_values))
    rd = Reading(delta=np.array([0.001, 0, 0, 0, 0, 0.01]), frame="link", events=("rezero",))
    rec = Recorder()
    path = rec.start(tmp_path, {"minidelta": minidelta_source})
    rec.solver("minidelta", 1.0, d)
    rec.sensor("minidelta", "spaceball 1", 1.0, reading_data(rd, node=30, buttons=[1, 0]))
    rec.stop()
    r = open_recording(path)
    (_, m), = r.solver("minidelta")
    assert m["target_error"] == pytest.approx(res.target_error, rel=1e-15) and m["iterations"] == res.iterations
    (_, s), = r.sensor("minidelta", "spaceball 1")
    assert s["delta"] == [0.001, 0, 0, 0, 0, 0.01] and s["frame"] == "link"
    assert s["events"] == ["rezero"] and s["buttons"] == [1, 0] and s["node"] == 30
    assert "/minidelta/sensors/spaceball_1" in r.counts
