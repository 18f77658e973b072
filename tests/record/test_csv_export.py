"""CSV export: one row per commanded sample, GUI units (deg, mm), a header that says so."""

from __future__ import annotations

import csv

import numpy as np

from cinegen_app.record.csv_export import export_csv
from cinegen_app.record.recorder import Recorder, RobotSource

from .conftest import scripted_session


def _rows(path):
    lines = path.read_text().splitlines()
    comments = [l for l in lines if l.startswith("#")]
    data = list(csv.reader([l for l in lines if not l.startswith("#")]))
    return comments, data[0], data[1:]


def test_csv_matches_the_samples(tmp_path, minidelta_source):
    rec = Recorder()
    path = rec.start(tmp_path, {"minidelta": minidelta_source})
    sent = scripted_session(rec)
    rec.stop()
    out = tmp_path / "out.csv"
    assert export_csv(path, out) == len(sent["t"])
    comments, header, rows = _rows(out)
    assert any("deg" in c and "mm" in c for c in comments)
    assert header == ["time_s", "minidelta/joint1 [deg]", "minidelta/joint11 [deg]", "minidelta/joint21 [deg]"]
    A = np.array([[float(x) for x in r] for r in rows])
    np.testing.assert_allclose(A[:, 0], sent["t"] - sent["t"][0], atol=2e-6)
    np.testing.assert_allclose(A[:, 1:], sent["q"] * 180.0 / np.pi, rtol=1e-12)


def test_prismatic_in_mm_and_kinds_from_the_attached_text(tmp_path):
    text = """RAFF Slide
robot slide {
  link 1 { pred 0 parameters { r 0 } type prismatic limits { 0 300 } }
  link 2 { pred 1 parameters { theta 10 } type revolute }
}
"""
    rec = Recorder()
    # no joint kinds given: the export parses the attached RAFF text
    path = rec.start(tmp_path, {"slide": RobotSource(text=text, filename="slide.raff")})
    rec.joints("slide", "commanded", 5.0, ["joint1", "joint2"], [0.125, np.pi / 2])
    rec.joints("slide", "commanded", 5.5, ["joint1", "joint2"], [0.25, -np.pi / 4])
    rec.stop()
    out = tmp_path / "s.csv"
    assert export_csv(path, out) == 2
    _, header, rows = _rows(out)
    assert header == ["time_s", "slide/joint1 [mm]", "slide/joint2 [deg]"]
    np.testing.assert_allclose([[float(x) for x in r] for r in rows], [[0.0, 125.0, 90.0], [0.5, 250.0, -45.0]])


def test_cli_export_and_bad_file(tmp_path, minidelta_source, capsys):
    from cinegen_app.cli import main

    rec = Recorder()
    path = rec.start(tmp_path, {"minidelta": minidelta_source})
    sent = scripted_session(rec, n=20)
    rec.stop()
    out = tmp_path / "cli.csv"
    assert main(["export", str(path), "--csv", str(out)]) == 0
    assert len(_rows(out)[2]) == len(sent["t"])
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"not an mcap file at all")
    assert main(["export", str(bad), "--csv", str(tmp_path / "x.csv")]) == 2
    assert "bad.mcap" in capsys.readouterr().err
