"""Measured telemetry in a recording: written on /<robot>/joints/measured, read back, exported in CSV."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from cinegen_app.record import channels as C
from cinegen_app.record.csv_export import export_csv
from cinegen_app.record.reader import open_recording
from cinegen_app.record.recorder import Recorder

NAMES = ["joint1", "joint11", "joint21"]


def _write(tmp_path, source, fmt="json"):
    rec = Recorder()
    path = rec.start(tmp_path, {"minidelta": source}, fmt=fmt)
    truth = []
    for k in range(50):
        t = 100.0 + 0.01 * k
        q = np.array([0.1, 0.2, 0.3]) + 0.001 * k
        rec.joints("minidelta", "commanded", t, NAMES, q, np.zeros(3))
        if k % 2 == 0:
            tel = {"effort": [1.0 * k, -2.0, 0.5], "temperature": [25.0 + k, 30.0, 26.0],
                   "fields": {"current": [0.1 * k, 0.2, 0.3]}, "units": {"current": "A"}, "ack": 1000 + k,
                   "latency": 0.2 + 0.001 * k}
            # the robot sends its joints in another order: recorded as sent, read back by name
            order = [2, 0, 1]
            shuffled = {key: ([v[i] for i in order] if isinstance(v, list) else v) for key, v in tel.items()}
            shuffled["fields"] = {"current": [tel["fields"]["current"][i] for i in order]}
            rec.joints("minidelta", "measured", t + 0.005, [NAMES[i] for i in order], q[order] - 0.01, np.zeros(3),
                       shuffled)
            truth.append((t + 0.005, tel))
    rec.stop()
    return path, truth


def test_measured_telemetry_round_trips_and_the_schema_says_so(tmp_path, minidelta_source):
    path, truth = _write(tmp_path, minidelta_source)
    s = open_recording(path).series("minidelta", "measured")
    cols = [NAMES.index(n) for n in s.names]  # the reader keeps the first sample's joint order
    truth = [(t, {k: ([v[c] for c in cols] if isinstance(v, list) else v) for k, v in tel.items()}
              | {"fields": {"current": [tel["fields"]["current"][c] for c in cols]}}) for t, tel in truth]
    assert set(s.series) == {"effort", "temperature", "current"} and s.units == {"current": "A"}
    for key in ("effort", "temperature"):
        np.testing.assert_allclose(s.series[key], [tel[key] for _, tel in truth])
    np.testing.assert_allclose(s.series["current"], [tel["fields"]["current"] for _, tel in truth])
    np.testing.assert_array_equal(s.ack, [tel["ack"] for _, tel in truth])
    np.testing.assert_allclose(s.latency, [tel["latency"] for _, tel in truth])
    schema = json.loads(C.schema_bytes("sensor_msgs/JointState"))
    assert {"temperature", "fields", "units", "ack", "latency"} <= set(schema["properties"])
    # the commanded channel carries none of it
    assert open_recording(path).series("minidelta", "commanded").series == {}


def test_csv_exports_the_telemetry_columns(tmp_path, minidelta_source):
    path, truth = _write(tmp_path, minidelta_source)
    out = tmp_path / "t.csv"
    rows = export_csv(path, out)
    assert rows == 50 + 25  # commanded samples, then the measured ones between them
    lines = [l for l in out.read_text().splitlines() if not l.startswith("#")]
    data = list(csv.reader(lines))
    header, body = data[0], data[1:]
    assert header[:4] == ["time_s", "minidelta/joint1 [deg]", "minidelta/joint11 [deg]", "minidelta/joint21 [deg]"]
    assert "minidelta/joint11 temperature [°C]" in header and "minidelta/joint1 effort [N·m]" in header
    assert "minidelta/joint21 current [A]" in header and "minidelta latency [ms]" in header
    t0 = 100.0
    col = header.index("minidelta/joint1 temperature [°C]")
    lat = header.index("minidelta latency [ms]")
    got = [(float(r[0]), float(r[col]), float(r[lat])) for r in body if r[col]]
    assert len(got) == len(truth)
    for (t, T, L), (tt, tel) in zip(got, truth):
        assert t == pytest.approx(tt - t0, abs=2e-6)
        assert T == pytest.approx(tel["temperature"][0]) and L == pytest.approx(tel["latency"] * 1000)


def test_ros2_recording_keeps_the_effort(tmp_path, minidelta_source):
    path, truth = _write(tmp_path, minidelta_source, fmt="ros2")
    s = open_recording(path).series("minidelta", "measured")
    cols = [NAMES.index(n) for n in s.names]
    np.testing.assert_allclose(s.series["effort"], [[tel["effort"][c] for c in cols] for _, tel in truth])


def test_replay_shows_the_recorded_telemetry_at_the_replay_time(tmp_path, minidelta_source):
    import viser

    from cinegen_app.scene.replay.player import Replay

    path, truth = _write(tmp_path, minidelta_source)
    rec = open_recording(path)
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    replay = Replay(server, rec)
    try:
        k = 7
        t_k, tel = truth[k]
        replay.seek(t_k + 0.004 - rec.start)  # between measured sample k and k + 1
        text = replay.telemetry_md.content
        assert f"latency {tel['latency'] * 1000:.0f} ms" in text and "temperature (°C)" in text and "current (A)" in text
        row = next(line for line in text.splitlines() if line.startswith("| joint11 |"))
        j = NAMES.index("joint11")
        cells = [c.strip() for c in row.strip("|").split("|")][1:]
        s = rec.series("minidelta", "measured")
        expect = {"effort": tel["effort"][j], "temperature": tel["temperature"][j], "current": tel["fields"]["current"][j]}
        assert [float(x) for x in cells] == pytest.approx([expect[key] for key in s.series], rel=1e-3)
    finally:
        replay.close()
        server.stop()
