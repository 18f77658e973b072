"""Recording a live session of `cinegen serve robots/minidelta.raff` driven by the headless client.

Truths: what the client sent (the drag poses) and saw (the published link poses, decomposed
into joint values with the Khalil-Kleinfinger definition in tests/truth.py, see
`joint_values_from_poses`), the engine's own step counters (written as `engine.stats` events
at start and stop), and the `mcap` package's own readers (the summary-based `make_reader` for
a finished file, the `NonSeekingReader` for a file cut short).
"""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path

import numpy as np
import pytest

import truth

from e2e_helpers import settled

from cinegen_app.client import Client
from cinegen_app.library import robots_dir
from cinegen_app.testing import ServerProcess

REPO = Path(__file__).resolve().parents[2]
ROBOTS = robots_dir()

pytestmark = pytest.mark.e2e

ROOT = "/robots/minidelta"
GIZMO = f"{ROOT}/gizmos/30"
PLATFORM = f"{ROOT}/links/30"
CHANNELS = ("/minidelta/joints/commanded", "/minidelta/targets", "/minidelta/sensors/gizmo30",
            "/minidelta/solver", "/events")


def _drag(c: Client, n: int = 30, step=(0.03, 0.015, -0.03), pause: float = 0.02) -> list[np.ndarray]:
    """Drag the platform's gizmo along a straight line in n updates; return the poses sent."""
    start = c.pose(GIZMO)
    path = []
    for i in range(1, n + 1):
        t = start.copy()
        t[:3, 3] += np.asarray(step) * i / n
        path.append(t)
    c.drag_start(GIZMO)
    try:
        for t in path:
            c.drag_update(GIZMO, t)
            time.sleep(pause)
        c.wait_for(lambda: np.linalg.norm(c.pose(PLATFORM)[:3, 3] - path[-1][:3, 3]) < 1e-3, timeout=10,
                   what="the platform within 1 mm of the last target")
    finally:
        c.drag_end(GIZMO)
    return path


def _messages(path: Path) -> dict[str, list]:
    """{topic: [(log_time ns, decoded JSON)]} in file order, with the mcap package's summary reader."""
    import json

    from mcap.reader import make_reader

    out: dict[str, list] = {}
    with open(path, "rb") as f:
        reader = make_reader(f)
        assert reader.get_summary() is not None, "a finished recording has a summary section"
        for _, channel, message in reader.iter_messages(log_time_order=False):
            out.setdefault(channel.topic, []).append((message.log_time, json.loads(message.data)))
    return out


@pytest.fixture(scope="module")
def recorded(tmp_path_factory, robot_model, joints_from_poses):
    """`cinegen serve minidelta.raff --record DIR`: drag, settle, note what the client saw, Ctrl-C."""
    out = tmp_path_factory.mktemp("recorded")
    srv = ServerProcess([ROBOTS / "minidelta.raff"], cwd=REPO, extra_args=["--record", str(out)])
    try:
        with Client.connect(srv.url) as c:
            c.wait_for_scene()
            settled(c, PLATFORM)
            path = _drag(c)
            settled(c, PLATFORM)
            time.sleep(0.3)  # the engine converged and idles: the last commanded q is final
            snap = c.poses()
            seen = joints_from_poses(robot_model("minidelta"), snap, ROOT)
            base = snap[f"{ROOT}/base"]
            platform = np.linalg.inv(base) @ snap[PLATFORM]
    finally:
        code = srv.stop()
    files = sorted(out.glob("*.mcap"))
    sent = [np.linalg.inv(base) @ T for T in path]  # the recording is in the robot's base frame
    return {"code": code, "files": files, "sent": sent, "seen": seen, "platform": platform,
            "output": srv.output}


def test_cli_recording_has_every_channel_and_the_engine_steps(recorded):
    """Ctrl-C ends `cinegen serve --record` with status 0 and one finished MCAP file holding every
    channel; one commanded sample and one solver sample per engine step (the engine's counters
    in the engine_stats events at start and stop, within 3), at most one per engine tick; log
    times non-decreasing on every channel, equal to the header stamps."""
    assert recorded["code"] == 0, recorded["output"]
    (path,) = recorded["files"]
    msgs = _messages(path)
    for topic in CHANNELS:
        assert msgs.get(topic), f"{topic} missing from {sorted(msgs)}"
    stats = [m["detail"] for _, m in msgs["/events"] if m["kind"] == "engine_stats"]
    assert len(stats) == 2, "engine_stats at start and at stop"
    steps = stats[1]["steps"] - stats[0]["steps"]
    n_cmd = len(msgs["/minidelta/joints/commanded"])
    assert steps > 10
    assert abs(n_cmd - steps) <= 3, f"{n_cmd} commanded samples for {steps} engine steps"
    assert len(msgs["/minidelta/solver"]) == n_cmd
    ticks = stats[1]["ticks"] - stats[0]["ticks"]
    assert n_cmd <= ticks + 3, "at most one step per engine tick"
    for topic, items in msgs.items():
        ns = [x for x, _ in items]
        assert ns == sorted(ns), f"{topic}: log times go back"
        stamps = [m["header"]["stamp"]["sec"] * 10**9 + m["header"]["stamp"]["nsec"] for _, m in items]
        assert stamps == ns, f"{topic}: header stamps differ from log times"
    kinds = [m["kind"] for _, m in msgs["/events"]]
    assert kinds[0] == "record_start" and kinds[-1] == "record_stop"


def test_commanded_joints_are_what_the_client_saw(recorded, robot_model):
    """The last commanded sample is the joint vector whose published poses the client decomposed
    (float32 on the wire: 1e-5 rad); the recorded robot text is the file on disk; the last gizmo
    reading and target are the last pose the client sent; the platform FK of the recorded joints
    (tests/truth.py, independent of cinegen's kinematics) is where the client saw it."""
    from cinegen_app.record.reader import open_recording

    (path,) = recorded["files"]
    rec = open_recording(path)
    assert not rec.truncated
    assert rec.robots["minidelta"].text == (ROBOTS / "minidelta.raff").read_text()
    s = rec.series("minidelta")
    robot = robot_model("minidelta")
    by_name = {robot.node(j).joint_name: j for j in robot.links if robot.links[j].joint != "fixed"}
    last = dict(zip(s.names, s.position[-1]))
    for name, jid in by_name.items():
        assert last[name] == pytest.approx(recorded["seen"][jid], abs=1e-5), name
    fk = truth.fk(robot, {by_name[n]: v for n, v in last.items()})
    np.testing.assert_allclose(fk[30][:3, 3], recorded["platform"][:3, 3], atol=1e-5)
    sent = recorded["sent"][-1]
    _, reading = rec.sensor("minidelta", "gizmo30")[-1]
    p = reading["pose"]["position"]
    np.testing.assert_allclose([p["x"], p["y"], p["z"]], sent[:3, 3], atol=1e-6)
    _, tg = rec.targets("minidelta")[-1]
    (target,) = tg["targets"]
    assert target["node"] == 30 and target["sensor"] == "gizmo"
    tp = target["pose"]["position"]
    np.testing.assert_allclose([tp["x"], tp["y"], tp["z"]], sent[:3, 3], atol=1e-6)
    assert np.all(np.isfinite(s.velocity))


def test_replay_shows_the_app_recording(recorded):
    """`cinegen replay`'s scene of the app's file: the robot rebuilt from the attachment, its links
    where the recorded joints put them (tests/truth.py FK of the sample), at mid-recording."""
    import viser

    from cinegen_app.record.reader import open_recording
    from cinegen_app.scene.replay.player import build_scene, sample_index, show_at

    (path,) = recorded["files"]
    rec = open_recording(path)
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        drawings, _ = build_scene(server, rec)
        (_, cmd, ghost), = drawings
        assert ghost is None  # no robot driver: no measured channel
        s = rec.series("minidelta")
        t = float(s.t[0] + 0.5 * (s.t[-1] - s.t[0]))
        show_at(rec, drawings, t, {})
        k = sample_index(s.t, t)
        robot = cmd.robot
        by_name = {robot.node(j).joint_name: j for j in cmd.kin.joints}
        fk = truth.fk(robot, {by_name[n]: v for n, v in zip(s.names, s.position[k]) if n in by_name})
        for nid in (5, 15, 25, 30):
            np.testing.assert_allclose(cmd.handles[nid].position, fk[nid][:3, 3], atol=1e-9)
    finally:
        server.stop()


def test_sigkill_mid_recording_leaves_a_readable_file(tmp_path):
    """SIGKILL `cinegen serve --record` while dragging: the file has no summary, the mcap streaming
    reader yields its messages up to the cut, `open_recording` says truncated and holds the
    commanded samples of the drag up to the last flush (0.5 s period; within 2 s of the kill)."""
    from mcap.reader import NonSeekingReader

    from cinegen_app.record.reader import open_recording

    srv = ServerProcess([ROBOTS / "minidelta.raff"], cwd=REPO, extra_args=["--record", str(tmp_path)])
    try:
        with Client.connect(srv.url) as c:
            c.wait_for_scene()
            start = c.pose(GIZMO)
            c.drag_start(GIZMO)
            t_end = time.monotonic() + 2.0
            i = 0
            while time.monotonic() < t_end:  # keep the engine stepping up to the kill
                T = start.copy()
                T[:3, 3] += 0.01 * np.array([np.cos(i * 0.1) - 1.0, np.sin(i * 0.1), 0.0])
                c.drag_update(GIZMO, T)
                i += 1
                time.sleep(0.01)
            killed_at = time.time()
            os.killpg(srv.proc.pid, signal.SIGKILL)
            srv.proc.wait(10)
    finally:
        srv.stop()
    (path,) = sorted(tmp_path.glob("*.mcap"))
    n, cut = 0, None
    with open(path, "rb") as f:
        try:
            for _ in NonSeekingReader(f).iter_messages(log_time_order=False):
                n += 1
        except Exception as exc:  # the cut-off end
            cut = exc
    assert n > 0
    rec = open_recording(path)
    assert rec.truncated and rec.problem
    s = rec.series("minidelta")
    assert s is not None and len(s) > 50
    assert sum(rec.counts.values()) == n if cut is not None else sum(rec.counts.values()) >= n
    assert killed_at - s.t[-1] < 2.0, f"the last {killed_at - s.t[-1]:.2f} s before the kill are lost"
    assert np.all(np.diff(s.t) > 0)


def test_record_checkbox_starts_and_stops_a_recording(tmp_path):
    """Without --record: the "Record" checkbox (off at start) starts a recording into recordings/ of
    the working directory when ticked, the status line names the file; unticking finishes it (a
    readable file with the drag's commanded samples between record_start and record_stop)."""
    from cinegen_app.record.reader import open_recording

    srv = ServerProcess([ROBOTS / "minidelta.raff"], cwd=tmp_path)
    try:
        with Client.connect(srv.url) as c:
            c.wait_for_scene()
            assert c.gui_value("Record") is False
            assert not (tmp_path / "recordings").exists()
            c.set_value("Record", True)
            files = c.wait_for(lambda: sorted((tmp_path / "recordings").glob("*.mcap")), timeout=60,
                               what="a recording file")
            c.wait_for(lambda: any(t.startswith("Recording `") and files[0].name in t for t in c.gui_texts()),
                       timeout=60, what="the status line naming the file")
            _drag(c, n=10)
            c.set_value("Record", False)
            c.wait_for(lambda: any(t == f"Last recording: `{files[0].name}`" for t in c.gui_texts()),
                       timeout=60, what="the status line naming the finished file")
            assert c.gui_value("Record") is False
    finally:
        assert srv.stop() == 0
    rec = open_recording(files[0])
    assert not rec.truncated
    kinds = [m["kind"] for _, m in rec.events]
    assert kinds[0] == "record_start" and kinds[-1] == "record_stop"
    assert len(rec.series("minidelta")) > 5


def test_record_into_an_unwritable_place_is_an_error(tmp_path):
    """`cinegen serve --record DIR` where DIR cannot be created (a file is in the way): exit status 2,
    the reason on stderr naming the directory."""
    import subprocess
    import sys

    blocker = tmp_path / "file"
    blocker.write_text("x")
    env = dict(os.environ, PYTHONPATH=str(REPO), NUMBA_NUM_THREADS="1")
    p = subprocess.run([sys.executable, "-m", "cinegen_app.cli", "serve", str(ROBOTS / "minidelta.raff"),
                        "--port", "0", "--record", str(blocker / "rec")], capture_output=True, text=True,
                       env=env, timeout=120)
    assert p.returncode == 2, p.stdout + p.stderr
    assert "--record" in p.stderr and str(blocker / "rec") in p.stderr


def test_app_recording_exports_and_publishes(recorded, tmp_path):
    """The app's file through `export_csv` (one row per commanded sample, the last row the last
    sample in degrees, the MiniDelta's joints being revolute) and `publish` (index, viewer and
    the .viser scene)."""
    import csv

    from cinegen_app.record.csv_export import export_csv
    from cinegen_app.scene.replay.static_page import publish
    from cinegen_app.record.reader import open_recording

    (path,) = recorded["files"]
    s = open_recording(path).series("minidelta")
    out = tmp_path / "out.csv"
    assert export_csv(path, out) == len(s)
    rows = [r for r in csv.reader(l for l in out.read_text().splitlines() if not l.startswith("#"))]
    header, last = rows[0], rows[-1]
    assert len(rows) == len(s) + 1
    for j, name in enumerate(s.names):
        col = header.index(f"minidelta/{name} [deg]")
        assert float(last[col]) == pytest.approx(np.degrees(s.position[-1, j]), abs=1e-6)
    index = publish(path, tmp_path / "site")
    site = index.parent
    assert (site / "viewer").is_dir() and (site / f"{path.stem}.viser").stat().st_size > 1000


def test_sigterm_finishes_the_recording(tmp_path):
    """SIGTERM (a supervisor stopping the app) ends `cinegen serve --record` with status 0 and a
    finished file (summary present, record_stop last)."""
    srv = ServerProcess([ROBOTS / "minidelta.raff"], cwd=REPO, extra_args=["--record", str(tmp_path)])
    try:
        with Client.connect(srv.url) as c:
            c.wait_for_scene()
            _drag(c, n=5)
        srv.proc.send_signal(signal.SIGTERM)
        assert srv.proc.wait(30) == 0
    finally:
        srv.stop()
    (path,) = sorted(tmp_path.glob("*.mcap"))
    msgs = _messages(path)
    assert msgs["/events"][-1][1]["kind"] == "record_stop"
    assert len(msgs["/minidelta/joints/commanded"]) > 3
