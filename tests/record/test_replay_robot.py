"""Replay onto a robot: a recorded Panda session streamed through the robot link to the simulated robot.

Truths: the recorded joints (written by the test), the documented default limits (30 deg/s and
90 deg/s^2 for a revolute joint: the Panda RAFF gives none), the reference forward kinematics.
"""

from __future__ import annotations

import argparse
import math
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from cinegen_app.record.reader import open_recording
from cinegen_app.record.recorder import Recorder, joint_names_and_kinds, robot_source_from_file

from .conftest import ROOT

PANDA = ROOT / "robots" / "panda.raff"
VMAX, AMAX = math.radians(30.0), math.radians(90.0)  # docs/robot-link.md defaults
LATENCY = 0.05
T0 = 1_767_225_600.0
SECONDS, RATE = 2.0, 50.0
COMMAND_RATE = 100.0  # the robot link's command rate, Hz


def wait_for(cond, timeout=20.0, what="condition"):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return
        time.sleep(0.02)
    raise AssertionError(f"timed out waiting for {what}")


def wait_still(value, quiet=0.3, timeout=10.0, what="value"):
    """Wait until value() has not changed for `quiet` seconds; returns it."""
    end = time.monotonic() + timeout
    last, since = value().copy(), time.monotonic()
    while time.monotonic() < end:
        time.sleep(0.02)
        now = value()
        if not np.array_equal(now, last):
            last, since = now.copy(), time.monotonic()
        elif time.monotonic() - since >= quiet:
            return last
    raise AssertionError(f"timed out waiting for {what} to stay still")


def recorded_q(k: int, home: np.ndarray) -> np.ndarray:
    """The recorded motion: joint 1 ramps by 0.2 rad, joint 2 swings 0.08 rad (well within the limits)."""
    t = k / RATE
    q = home.copy()
    q[0] += 0.2 + 0.1 * t
    q[1] += 0.08 * math.sin(math.pi * t)
    return q


@pytest.fixture(scope="module")
def panda_recording(tmp_path_factory):
    from cinegen_app.kinematics.tree import Kinematics
    from cinegen_app.raff.parser import load_raff

    robot = load_raff(PANDA).robots["panda"]
    kin = Kinematics(robot)
    names, _ = joint_names_and_kinds(robot)
    assert names == [robot.node(j).joint_name for j in kin.joints]
    rec = Recorder()
    path = rec.start(tmp_path_factory.mktemp("replay-robot"), {"panda": robot_source_from_file(PANDA)})
    n = int(SECONDS * RATE)
    qs = []
    for k in range(n + 1):
        q = recorded_q(k, kin.home())
        qs.append(q)
        rec.joints("panda", "commanded", T0 + k / RATE, names, q, np.zeros_like(q))
    rec.stop()
    return path, np.array(qs), kin.home()


def _args(**kw):
    a = argparse.Namespace(driver="sim", latency=LATENCY, command_rate=COMMAND_RATE, zenoh_connect=[], zenoh_listen=[],
                           zenoh_format="json", zenoh_scouting=False)
    for k, v in kw.items():
        setattr(a, k, v)
    return a


@pytest.fixture
def replay(panda_recording):
    import viser

    from cinegen_app.scene.replay.player import Replay

    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    rp = Replay(server, open_recording(panda_recording[0]), _args())
    (robot,) = rp.robots
    sent = []
    driver = robot.link.driver
    send = driver.send

    def capture(stamp, names, position, velocity):
        sent.append((stamp, np.array(position, dtype=float), np.array(velocity, dtype=float)))
        send(stamp, names, position, velocity)

    driver.send = capture
    rp.start_robots()
    wait_for(lambda: robot.link.link == "ok", what="the sim link")
    try:
        yield rp, robot, sent
    finally:
        rp.close()
        server.stop()


def assert_within_limits(sent, start=0):
    """Every consecutive pair of commands: |dq| <= vmax dt and |dv| <= amax dt (dt from the stamps)."""
    rows = list(sent[start:])  # one snapshot: the command thread appends meanwhile
    st = np.array([s for s, _, _ in rows])
    p = np.array([q for _, q, _ in rows])
    v = np.array([w for _, _, w in rows])
    dt = np.diff(st)[:, None]
    assert np.all(dt > 0)
    assert np.all(np.abs(v) <= VMAX * (1 + 1e-12))
    assert np.all(np.abs(np.diff(p, axis=0)) <= VMAX * dt * (1 + 1e-9) + 1e-12)
    assert np.all(np.abs(np.diff(v, axis=0)) <= AMAX * dt * (1 + 1e-9) + 1e-12)


def measured(robot):
    return robot.link.status().measured


def test_enable_off_holds_then_follows_within_limits(replay, panda_recording):
    rp, robot, sent = replay
    _, qs, home = panda_recording
    assert rp.panel.enable_box.label == "Enable motion" and rp.panel.enable_box.value is False
    assert rp.panel.stop_button.label == "Stop"
    np.testing.assert_allclose(robot.limits.vmax, VMAX)
    # Enable off: the whole recording plays, the simulated robot stays where it started (home)
    rp.playing = True
    wait_for(lambda: not rp.playing, what="the end of playback")
    n0 = len(sent)
    time.sleep(0.3)
    assert len(sent) > n0  # the stream goes on (holding)
    np.testing.assert_allclose(measured(robot), home, atol=1e-12)
    np.testing.assert_allclose(sent[-1][1], home, atol=1e-12)

    # Enable on, play from the start: the robot moves home -> recorded start -> along the recording
    rp.seek(0.0)
    assert rp.panel.set_enabled(True) and rp.panel.enable_box.value is True
    wait_for(lambda: np.max(np.abs(measured(robot) - qs[0])) < 1e-6, what="the recorded start")
    trail = []
    rp.playing = True
    while rp.playing:
        trail.append(measured(robot))
        time.sleep(0.02)
    wait_for(lambda: np.max(np.abs(measured(robot) - qs[-1])) < 1e-6, what="the recorded end")
    # the measured robot went along the recorded path (each sample near some recorded sample)
    trail = np.array(trail)
    dist = np.min(np.max(np.abs(trail[:, None, :] - qs[None, :, :]), axis=2), axis=1)
    assert dist.max() < 0.01, dist.max()
    assert np.ptp(trail[:, 0]) > 0.15  # it did move along joint 1 during playback
    assert_within_limits(sent)

    # the ghost: /robots/panda/measured/links/<id> at the reference FK of the measured q
    kin = robot.drawing.kin

    def ghost_off():  # the replay's loop redraws the ghost about 30 times a second
        ref = kin.forward_reference(measured(robot))
        # viser keeps a node's pose when the new one is np.allclose to it (rtol 1e-5, atol 1e-8):
        # once the robot creeps to its end by smaller steps the drawing stays within that of it
        return [nid for nid in kin.joints
                if not np.allclose(ref[nid][:3, 3], robot.ghost.handles[nid].position, rtol=1e-5, atol=1e-8)]

    wait_for(lambda: not ghost_off(), what="the ghost at the measured pose")
    for nid in kin.joints:
        assert robot.ghost.handles[nid].name == f"/robots/panda/measured/links/{nid}"
    assert robot.ghost.root == "/robots/panda/measured"
    assert "link **ok**" in robot.status_line()


def test_scrub_jump_is_shaped_and_stop_brakes(replay, panda_recording):
    rp, robot, sent = replay
    _, qs, home = panda_recording
    assert rp.panel.set_enabled(True)
    rp.seek(SECONDS)  # a jump of 0.4 rad on joint 1 from home
    wait_for(lambda: np.max(np.abs(measured(robot) - qs[-1])) < 1e-6, timeout=30, what="the recorded end")
    k_jump = len(sent)
    rp.seek(0.0)  # scrub back: a 0.2 rad step in the target
    wait_for(lambda: len(sent) > k_jump + 20, what="commands after the jump")
    assert_within_limits(sent, k_jump - 1)
    step = np.max(np.abs(sent[k_jump][1] - sent[k_jump - 1][1]))
    dt = sent[k_jump][0] - sent[k_jump - 1][0]
    assert step <= AMAX * dt * dt * (1 + 1e-9) + 1e-12  # from rest: one tick of a*dt^2, not 0.2 rad
    # Stop mid-transition: standstill within the acceleration limit, latched, Enable off, paused
    rp.playing = True
    wait_for(lambda: abs(sent[-1][2][0]) > 0.5 * VMAX, what="speed")
    v0 = abs(sent[-1][2][0])
    rp.panel.stop()
    # every command from here on was shaped after Stop (one sent while stop() ran may still have
    # been accelerating: counting from before the call raced with the command thread)
    k_stop = len(sent)
    assert rp.panel.enable_box.value is False and robot.link.stopped and not rp.playing
    wait_for(lambda: robot.link.shaper.at_rest, what="standstill")
    k_rest = len(sent)
    assert_within_limits(sent, k_stop - 1)
    speed = np.abs(np.array([w for _, _, w in sent[k_stop - 1:k_rest]]))
    assert np.all(np.diff(speed, axis=0) <= 1e-15)  # every joint only slows down after Stop
    assert np.all(sent[k_rest - 1][2] == 0.0)
    # time-optimal braking: every tick after Stop takes AMAX dt off each joint's speed (or what is
    # left), dt being the tick's own (its stamps; the link caps a late tick at 3 command periods)
    stamps = np.array([t for t, _, _ in sent[k_stop - 1:k_rest]])
    dts = np.minimum(np.diff(stamps), 3.0 / COMMAND_RATE)[:, None]
    np.testing.assert_allclose(speed[1:], np.maximum(0.0, speed[:-1] - AMAX * dts), rtol=0, atol=1e-12)
    # the robot settles; the held command is re-synced onto it (docs/robot-link.md), one latency
    # after the measured state arrives
    held = wait_still(lambda: sent[-1][1], what="the held command")
    rp.seek(SECONDS)  # the timeline moves: a stopped robot does not
    time.sleep(0.3)
    np.testing.assert_allclose(sent[-1][1], held, atol=1e-12)
    # it stopped short of the recorded end: reaching v0 from rest and braking from it at AMAX at
    # most covers v0^2 / AMAX at least (less a tick's rounding)
    assert abs(held[0] - qs[-1][0]) > 0.9 * v0 ** 2 / AMAX, (held[0], v0)
    assert not rp.panel.enable_box.value


def test_recorded_joint_missing_in_robot_is_a_clear_error(tmp_path, capsys):
    from cinegen_app.commands.replay import main
    from cinegen_app.commands.serve import EXIT_BAD_FILE

    rec = Recorder()
    path = rec.start(tmp_path, {"panda": robot_source_from_file(PANDA)})
    rec.joints("panda", "commanded", T0, ["joint1", "wrist_extra"], [0.1, 0.2], [0.0, 0.0])
    rec.stop()
    args = _args(file=str(path), port=0, host="127.0.0.1")
    assert main(args) == EXIT_BAD_FILE
    err = capsys.readouterr().err
    assert "wrist_extra" in err and "not in the rebuilt robot" in err and "panda" in err


def test_ctrl_c_stops_the_link_and_exits(panda_recording, tmp_path):
    env = dict(os.environ, PYTHONPATH=str(ROOT), NUMBA_NUM_THREADS="1")
    with open(tmp_path / "stderr.txt", "w+") as err:
        p = subprocess.Popen([sys.executable, "-m", "cinegen_app.cli", "replay", str(panda_recording[0]),
                              "--port", "0", "--driver", "sim", "--latency", "0.02"],
                             stdout=subprocess.PIPE, stderr=err, text=True, env=env)
        try:
            for line in p.stdout:  # viser's banner first
                if line.startswith("CINEGEN replaying"):
                    break
            else:
                err.seek(0)
                pytest.fail(f"cinegen replay printed no URL: {err.read()}")
            p.send_signal(signal.SIGINT)
            assert p.wait(timeout=60) == 0
            err.seek(0)
            assert "Traceback" not in err.read()
        finally:
            if p.poll() is None:
                p.kill()
                p.wait()


def test_lost_link_unticks_enable_and_refuses_it(replay):
    rp, robot, sent = replay
    assert rp.panel.set_enabled(True)
    robot.link.driver.kill()  # the simulated controller dies: no more measured states
    wait_for(lambda: robot.link.link == "lost", what="link lost")
    wait_for(lambda: rp.panel.enable_box.value is False, what="Enable motion unticked")
    n = len(sent)
    time.sleep(0.2)
    assert len(sent) == n  # nothing is streamed while the link is lost
    assert rp.panel.set_enabled(True) is False and rp.panel.enable_box.value is False
    assert "link **lost**" in robot.status_line() and "link lost" in rp.panel.message
