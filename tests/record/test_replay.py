"""Replay: link poses follow the recorded joints; in Chromium the timeline plays the motion."""

from __future__ import annotations

import os
import subprocess
import sys
import time

import numpy as np
import pytest

import browser_helpers as B

from cinegen_app.record.demo import record_demo
from cinegen_app.record.reader import open_recording

from .conftest import ROOT


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    return record_demo(tmp_path_factory.mktemp("replay"), seconds=2.0, rate_hz=25.0)


def test_poses_follow_the_recording(demo):
    import viser

    from cinegen_app.scene.replay.player import build_scene, sample_index, show_at

    rec = open_recording(demo)
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        drawings, _ = build_scene(server, rec)
        (_, cmd, ghost), = drawings
        assert ghost is None  # no measured channel in the demo
        s = rec.series("minidelta")
        t = float(s.t[0] + 0.6 * (s.t[-1] - s.t[0]))
        targets: dict = {}
        show_at(rec, drawings, t, targets)
        k = sample_index(s.t, t)
        assert s.t[k] <= t < s.t[k + 1]
        # independent truth: the readable reference FK of the recorded joint vector
        ref = cmd.kin.forward_reference(cmd.q_from(s.names, s.position[k]))
        for nid in (5, 15, 25):
            np.testing.assert_allclose(cmd.handles[nid].position, ref[nid][:3, 3], atol=1e-9)
        tg = [m for tt, m in rec.targets("minidelta") if tt <= t][-1]["targets"][0]["pose"]["position"]
        np.testing.assert_allclose(targets[("minidelta", 30)].position, [tg[c] for c in "xyz"], atol=1e-12)
    finally:
        server.stop()


@pytest.mark.browser
def test_replay_timeline_in_chromium(demo):
    B.require_chromium()
    from playwright.sync_api import sync_playwright

    env = dict(os.environ, PYTHONPATH=str(ROOT), NUMBA_NUM_THREADS="1")
    srv = subprocess.Popen([sys.executable, "-m", "cinegen_app.cli", "replay", str(demo), "--port", "0"],
                           stdout=subprocess.PIPE, text=True, env=env)
    try:
        url = None
        for line in srv.stdout:
            if line.startswith("CINEGEN replaying"):
                url = line.rsplit(" at ", 1)[1].strip()
                break
        assert url, "cinegen replay printed no URL"
        with sync_playwright() as p:
            browser = B.launch(p)
            page = browser.new_page(viewport={"width": 900, "height": 640})
            page.goto(url)
            play = page.get_by_role("button", name="Play")
            play.wait_for(timeout=30_000)
            assert page.get_by_role("button", name="Pause").count() == 1
            assert page.get_by_text("Speed (x)").count() == 1 and page.get_by_text("Time (s)").count() == 1
            canvas = page.locator("canvas").first
            time.sleep(2.0)
            a = B.screenshot_array(canvas)
            play.click()
            time.sleep(1.0)
            b = B.screenshot_array(canvas)
            browser.close()
    finally:
        srv.terminate()
        assert srv.wait(10) == 0
    changed = (np.abs(a - b).max(axis=2) > 30).mean()
    assert changed > 0.002, changed


def test_replay_refuses_bad_input(tmp_path, capsys):
    from argparse import Namespace

    from cinegen_app.record.recorder import Recorder, RobotSource
    from cinegen_app.commands.replay import main

    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"nope")
    assert main(Namespace(file=str(bad), port=0)) == 2
    assert "bad.mcap" in capsys.readouterr().err
    rec = Recorder()
    path = rec.start(tmp_path, {"broken": RobotSource(text="RAFF X\nrobot broken { link 1 { pred 7 } }\n",
                                                      filename="broken.raff")})
    rec.joints("broken", "commanded", 1.0, ["joint1"], [0.0])
    rec.stop()
    assert main(Namespace(file=str(path), port=0)) == 2
    assert "cannot rebuild the recorded robot" in capsys.readouterr().err


def test_measured_ghost_follows_the_measured_channel(tmp_path):
    import viser

    from cinegen_app.record.recorder import Recorder, joint_names_and_kinds, robot_source_from_file
    from cinegen_app.raff.parser import load_raff
    from cinegen_app.scene.replay.player import build_scene, show_at

    from .conftest import MINIDELTA

    robot = load_raff(MINIDELTA).robots["minidelta"]
    names, _ = joint_names_and_kinds(robot)
    from cinegen_app.kinematics.tree import Kinematics
    home = Kinematics(robot).home()
    rec = Recorder()
    path = rec.start(tmp_path, {"minidelta": robot_source_from_file(MINIDELTA)})
    lagging = home.copy()
    lagging[0] += 0.1  # the measured motor 1 lags by 0.1 rad (loops need not close for drawing)
    rec.joints("minidelta", "commanded", 10.0, names, home)
    rec.joints("minidelta", "measured", 10.0, names, lagging)
    rec.stop()
    r = open_recording(path)
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        (_, cmd, ghost), = build_scene(server, r)[0]
        assert ghost is not None and ghost.root.endswith("_measured")
        show_at(r, [("minidelta", cmd, ghost)], 10.0)
        ref_c = cmd.kin.forward_reference(home)
        ref_m = cmd.kin.forward_reference(lagging)
        np.testing.assert_allclose(cmd.handles[2].position, ref_c[2][:3, 3], atol=1e-9)
        np.testing.assert_allclose(ghost.handles[2].position, ref_m[2][:3, 3], atol=1e-9)
        assert np.linalg.norm(ref_c[2][:3, 3] - ref_m[2][:3, 3]) > 0.005
    finally:
        server.stop()
