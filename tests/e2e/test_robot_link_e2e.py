"""`cinegen robot-sim` + `cinegen serve --driver zenoh` + the headless client, real processes on loopback.

Truths: the joint limits of robots/panda.raff (the defaults of docs/robot-link.md where the file
gives none), the start pose given to robot-sim (`--initial`), the poses we drag to, the
time-optimal travel time of a velocity- and acceleration-limited joint (closed form), and a
third Zenoh session recording every command message on `cinegen/panda/command`.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from e2e_helpers import settled

from cinegen_app.client import Client
from cinegen_app.kinematics import Kinematics
from cinegen_app.raff.parser import load_raff
from cinegen_app.robot.drivers.zenoh_driver import open_session
from cinegen_app.robot.limits import joint_limits
from cinegen_app.testing import ServerProcess, free_port

pytestmark = pytest.mark.e2e

REPO = Path(__file__).resolve().parents[2]
PANDA = REPO / "robots" / "panda.raff"
LATENCY = 0.2  # s, one way
ROOT = "/robots/panda"
GIZMO, FLANGE, GHOST_FLANGE = f"{ROOT}/gizmos/8", f"{ROOT}/links/8", f"{ROOT}/measured/links/8"
START_DEG = [10.0, -20.0, 5.0, -100.0, 0.0, 90.0, 30.0]
OTHER_DEG = [-15.0, -10.0, 0.0, -110.0, 10.0, 100.0, 45.0]


def panda_limits():
    robot = load_raff(PANDA).robots["panda"]
    kin = Kinematics(robot)
    return kin, joint_limits(robot, kin)


def robot_sim(endpoint: str, initial_deg) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=str(REPO), NUMBA_NUM_THREADS="1")
    cmd = [sys.executable, "-m", "cinegen_app.cli", "robot-sim", str(PANDA), "--latency", str(LATENCY),
           "--initial=" + ",".join(f"{x:g}" for x in initial_deg), "--zenoh-listen", endpoint]
    return subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


class CommandRecorder:
    """A third Zenoh session: every command message on the key, with its arrival time."""

    def __init__(self, endpoint: str):
        self.session = open_session(connect=[endpoint])
        self.lock = threading.Lock()
        self.msgs: list[tuple[float, dict]] = []
        self.sub = self.session.declare_subscriber("cinegen/panda/command", self._on)

    def _on(self, sample) -> None:
        m = json.loads(sample.payload.to_bytes())
        with self.lock:
            self.msgs.append((time.time(), m))

    def count(self) -> int:
        with self.lock:
            return len(self.msgs)

    def since(self, k: int) -> list[dict]:
        with self.lock:
            return [m for _, m in self.msgs[k:]]

    def close(self) -> None:
        self.sub.undeclare()
        self.session.close()


def check_limits(msgs, limits, rel=1e-6) -> int:
    """Each consecutive pair of commands obeys |v| <= vmax, |dp| <= vmax dt, |dv| <= amax dt (dt from
    the stamps) and the position limits; returns the pairs checked."""
    n = 0
    for a, b in zip(msgs, msgs[1:]):
        assert a["name"] == limits.names and b["name"] == limits.names
        dt = b["stamp"] - a["stamp"]
        assert dt > 0, "stamps must increase"
        p0, p1 = np.array(a["position"]), np.array(b["position"])
        v0, v1 = np.array(a["velocity"]), np.array(b["velocity"])
        assert np.all(np.abs(v1) <= limits.vmax * (1 + rel)), f"velocity {v1} over {limits.vmax}"
        assert np.all(np.abs(p1 - p0) <= limits.vmax * dt * (1 + rel) + 1e-12), f"position step {p1 - p0} in {dt} s"
        assert np.all(np.abs(v1 - v0) <= limits.amax * dt * (1 + rel) + 1e-12), f"velocity step {v1 - v0} in {dt} s"
        assert np.all(p1 >= limits.lower - 1e-9) and np.all(p1 <= limits.upper + 1e-9)
        n += 1
    return n


def travel_time(dq, vmax, amax) -> float:
    """Time-optimal rest-to-rest time of the slowest joint: trapezoid or triangle profile."""
    dq = np.abs(dq)
    t = np.where(dq > vmax ** 2 / amax, dq / vmax + vmax / amax, 2.0 * np.sqrt(dq / amax))
    return float(t.max())


def link_text(c: Client) -> str:
    return "\n".join(t for t in c.gui_texts() if "driver **" in t)


def dist(c: Client, a: str, b: str) -> float:
    return float(np.linalg.norm(c.pose(a)[:3, 3] - c.pose(b)[:3, 3]))


def drag_to(c: Client, start: np.ndarray, offset, steps: int = 20) -> np.ndarray:
    c.drag_start(GIZMO)
    for i in range(1, steps + 1):
        t = start.copy()
        t[:3, 3] += np.asarray(offset) * i / steps
        c.drag_update(GIZMO, t)
        time.sleep(0.02)
    c.drag_end(GIZMO)
    return t


@pytest.fixture(scope="module")
def rig():
    """robot-sim (listening), the app (connecting), a recorder and a client; torn down in order."""
    ep = f"tcp/127.0.0.1:{free_port()}"
    sim = robot_sim(ep, START_DEG)
    state = {"sim": sim, "ep": ep}
    srv = rec = c = None
    try:
        srv = ServerProcess([PANDA], cwd=REPO, extra_args=["--driver", "zenoh", "--zenoh-connect", ep])
        rec = CommandRecorder(ep)
        c = Client.connect(srv.url)
        c.wait_for_scene()
        c.wait_for(lambda: "link ok" in link_text(c), timeout=30, what="link ok")
        state.update(srv=srv, rec=rec, c=c)
        yield state
    finally:
        code = None
        try:
            if c is not None:
                c.close()
            if rec is not None:
                rec.close()
            if srv is not None:
                code = srv.stop()
        finally:
            p = state["sim"]
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
                try:
                    p.wait(10)
                except subprocess.TimeoutExpired:
                    p.kill()
                    p.wait()
        assert srv is None or code == 0, f"cinegen serve exited with {code} on Ctrl-C:\n{srv.output}"


def test_commanded_robot_starts_at_the_measured_pose(rig):
    """robot-sim starts away from the RAFF home: the commanded robot starts there (every link of the
    commanded robot on its measured twin within 1 mm), Enable motion is off, the ghost is shown."""
    c = rig["c"]
    kin, limits = panda_limits()
    assert c.gui_value("Enable motion") is False
    c.wait_for(lambda: c.has_node(GHOST_FLANGE), timeout=10)
    c.wait_for(lambda: dist(c, FLANGE, GHOST_FLANGE) < 1e-3, timeout=10, what="commanded on measured")
    home_flange = kin.forward(kin.home())[8][:3, 3]
    start_flange = kin.forward(limits.from_gui(START_DEG))[8][:3, 3]
    base = c.pose(f"{ROOT}/base")
    flange_in_base = (np.linalg.inv(base) @ c.pose(FLANGE))[:3, 3]
    assert np.linalg.norm(flange_in_base - start_flange) < 1e-3, (link_text(c), rig["srv"].output)
    assert np.linalg.norm(flange_in_base - home_flange) > 0.05
    for link in c.links("panda"):
        assert dist(c, f"{ROOT}/links/{link}", f"{ROOT}/measured/links/{link}") < 1e-3


def test_motion_off_drag_moves_commanded_robot_only(rig):
    """Enable motion off: a 60 mm drag moves the commanded flange; the measured robot (ghost nodes)
    does not move at all, and the stream keeps commanding the measured position."""
    c, rec = rig["c"], rig["rec"]
    ghost_before = {n: c.pose(f"{ROOT}/measured/links/{n}") for n in c.links("panda")}
    k = rec.count()
    start = settled(c, FLANGE, quiet=0.4, timeout=15.0)
    target = drag_to(c, c.pose(GIZMO), [0.0, 0.06, 0.0])
    c.wait_for(lambda: np.linalg.norm(c.pose(FLANGE)[:3, 3] - target[:3, 3]) < 1e-3, timeout=10)
    assert np.linalg.norm(c.pose(FLANGE)[:3, 3] - start[:3, 3]) > 0.05
    time.sleep(1.0)
    for n, T in ghost_before.items():
        assert np.abs(c.pose(f"{ROOT}/measured/links/{n}") - T).max() < 1e-9, f"measured link {n} moved"
    msgs = rec.since(k)
    assert len(msgs) > 50
    pos = np.array([m["position"] for m in msgs])
    assert np.abs(pos - pos[0]).max() < 1e-9, "the stream must hold the measured position"
    assert "gap commanded–measured" in link_text(c)


def test_enable_motion_moves_the_robot_to_the_target_within_limits(rig):
    """Enable motion on: the measured flange reaches the commanded one within 1 mm, after at least the
    travel time of the slowest joint and at most travel + two latencies + 3 s; every command message
    obeys the velocity, acceleration and position limits."""
    c, rec = rig["c"], rig["rec"]
    kin, limits = panda_limits()
    k = rec.count()
    q_from = np.array(rec.since(k - 1)[0]["position"])
    t0 = time.monotonic()
    c.set_value("Enable motion", True)
    c.wait_for(lambda: "motion enabled" in link_text(c), timeout=5)
    c.wait_for(lambda: dist(c, FLANGE, GHOST_FLANGE) < 1e-3, timeout=30, what="measured on commanded")
    elapsed = time.monotonic() - t0
    time.sleep(0.5)
    msgs = rec.since(k)
    q_to = np.array(msgs[-1]["position"])
    t_travel = travel_time(q_to - q_from, limits.vmax, limits.amax)
    assert t_travel > 0.2
    assert t_travel * 0.9 <= elapsed <= t_travel + 2 * LATENCY + 3.0, (elapsed, t_travel)
    assert check_limits(msgs, limits) > 50
    assert c.gui_value("Enable motion") is True


def test_stop_mid_motion_decelerates_within_limits_and_latches(rig):
    """Enabled, a 200 mm drag starts the robot moving; Stop: the command reaches standstill within the
    limits, from its fastest point in the braking time |v| / amax (5 % + one tick), Enable motion
    switches off, and the command stays put afterwards."""
    c, rec = rig["c"], rig["rec"]
    _, limits = panda_limits()
    dt = 1.0 / 100.0  # the command period (serve's default --command-rate)
    assert c.gui_value("Enable motion") is True
    k = rec.count()
    drag_to(c, c.pose(GIZMO), [0.0, -0.2, 0.0], steps=10)
    c.wait_for(lambda: any(np.abs(m["velocity"]).max() > 0.3 * limits.vmax.min() for m in rec.since(k)),
               timeout=10, what="the robot moving")
    k_stop = rec.count()
    c.press("Stop")
    c.wait_for(lambda: c.gui_value("Enable motion") is False, timeout=5, what="Enable motion off")
    c.wait_for(lambda: "stopped (latched)" in link_text(c), timeout=5)
    time.sleep(2.5)
    msgs = rec.since(k)
    assert check_limits(msgs, limits) > 20
    after = rec.since(k_stop)
    v = np.array([m["velocity"] for m in after])
    stamps = np.array([m["stamp"] for m in after])
    at_rest = np.flatnonzero(np.abs(v).max(axis=1) == 0.0)
    assert at_rest.size, "the command never came to a standstill"
    # from the fastest command after the press, braking at amax takes |v| / amax of the link's own
    # clock: a tick's dt is the time since the last one, at most 3 periods (a late tick on a loaded
    # machine brakes by 3 periods' worth, docs/robot-link.md); the press itself reaches the server
    # some time after it was sent (1 s allowed on a loaded machine)
    peak = int(np.argmax((np.abs(v) / limits.amax).max(axis=1)))
    assert at_rest[0] > peak, "the command stood still before its fastest point"
    t_rest = float(np.minimum(np.diff(stamps[peak:at_rest[0] + 1]), 3 * dt).sum())
    assert 0.0 <= t_rest <= float((np.abs(v[peak]) / limits.amax).max()) * 1.05 + 0.05, (t_rest, v[peak])
    assert stamps[peak] - stamps[0] <= 1.0, "Stop took effect more than 1 s after it was pressed"
    pos = np.array([m["position"] for m in after[at_rest[0]:]])
    # latched: the command stays at standstill; the only change allowed is the hold's re-sync onto
    # the measured robot once it has settled on the command, never more than one tick of braking
    off = np.abs(pos - pos[0]).max(axis=1)
    assert (off <= limits.amax.min() * dt * dt + 1e-12).all(), \
        f"latched: the command moved {off.max():.3g} rad at message {int(np.argmax(off))} after standstill\n{link_text(c)}"


def test_killing_robot_sim_shows_link_lost_and_app_lives(rig):
    """SIGKILL robot-sim: the panel shows the link lost, commands stop, the app keeps serving."""
    c, rec = rig["c"], rig["rec"]
    rig["sim"].kill()
    rig["sim"].wait()
    c.wait_for(lambda: "**LOST**" in link_text(c), timeout=5, what="link lost shown")
    time.sleep(0.3)
    k = rec.count()
    time.sleep(1.0)
    assert rec.count() == k, "commands sent while the link is lost"
    assert rig["srv"].alive()
    c.press("Reset to home")  # the app still answers
    c.wait_frames(1)
    assert "link lost" in "\n".join(c.gui_texts())


def test_restarted_robot_sim_at_another_pose_gets_no_jump(rig):
    """robot-sim restarted at another pose: the link comes back, the first command equals the new
    measured pose within amax dt^2 per joint, and the commanded robot moves onto the measured one."""
    c, rec = rig["c"], rig["rec"]
    _, limits = panda_limits()
    k = rec.count()
    rig["sim"] = robot_sim(rig["ep"], OTHER_DEG)
    c.wait_for(lambda: "link ok" in link_text(c), timeout=30, what="link back")
    c.wait_for(lambda: rec.count() > k + 20, timeout=10)
    msgs = rec.since(k)
    first = np.array(msgs[0]["position"])
    dt = 1.0 / 100.0
    assert np.all(np.abs(first - limits.from_gui(OTHER_DEG)) <= limits.amax * dt ** 2 + 1e-9)
    assert check_limits(msgs, limits) > 10
    c.wait_for(lambda: dist(c, FLANGE, GHOST_FLANGE) < 1e-3, timeout=10, what="commanded resynced")
    assert c.gui_value("Enable motion") is False


def test_sim_driver_smoke():
    """`--driver sim`: the ghost exists, Enable motion on and a drag bring the measured flange onto
    the commanded one; Ctrl-C exits with status 0."""
    with ServerProcess([PANDA], cwd=REPO, extra_args=["--driver", "sim", "--latency", "0.05"]) as srv:
        with Client.connect(srv.url) as c:
            c.wait_for_scene()
            c.wait_for(lambda: "link ok" in link_text(c), timeout=20)
            c.wait_for(lambda: c.has_node(GHOST_FLANGE), timeout=10)
            c.set_value("Enable motion", True)
            c.wait_for(lambda: c.gui_value("Enable motion") is True and "motion enabled" in link_text(c), timeout=5)
            target = drag_to(c, c.pose(GIZMO), [0.04, 0.0, -0.03])
            c.wait_for(lambda: np.linalg.norm(c.pose(GHOST_FLANGE)[:3, 3] - target[:3, 3]) < 1e-3, timeout=20)
        assert srv.stop() == 0


def test_without_driver_nothing_changes(panda_server):
    """No --driver: no measured robot, no Robot link panel."""
    with Client.connect(panda_server.url) as c:
        c.wait_for_scene()
        assert not [n for n in c.nodes() if "/measured" in n]
        labels = c.gui_labels()
        assert "Enable motion" not in labels and "Stop" not in labels and "Robot link" not in labels


def test_zenoh_session_that_cannot_open_is_an_error_at_start():
    """A listen port somebody already listens on, and a malformed endpoint: exit status 1 with the
    endpoint in the message, before any server starts."""
    import socket

    env = dict(os.environ, PYTHONPATH=str(REPO), NUMBA_NUM_THREADS="1")
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        busy = f"tcp/127.0.0.1:{s.getsockname()[1]}"
        for endpoint, opt in ((busy, "--zenoh-listen"), ("tcp/127.0.0.1", "--zenoh-connect")):
            p = subprocess.run([sys.executable, "-m", "cinegen_app.cli", "serve", str(PANDA), "--port", "0",
                                "--driver", "zenoh", opt, endpoint], env=env, capture_output=True, text=True,
                               timeout=120)
            assert p.returncode == 1, (endpoint, p.stdout, p.stderr)
            assert "robot link" in p.stderr and endpoint in p.stderr, p.stderr
            assert "CINEGEN serving" not in p.stdout
