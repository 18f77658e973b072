"""Robot-link benchmark: gizmo update / set_target -> command message on the Zenoh key (median, p95), jitter.

`cinegen robot-sim` runs as a real process on loopback (scouting off, no latency); a third Zenoh
session records the command key.

- app: `cinegen serve robots/panda.raff --driver zenoh` as a process, motion enabled through the
  headless client, which drags the flange gizmo in 1 mm steps (each once the command stands
  still); the latency counts from sending the drag update to the arrival of the first command
  that moved (browser message, viser, engine step, link tick, Zenoh);
- link: a RobotLink with a ZenohDriver at 100 Hz in this process; from `RobotLink.set_target`
  to the arrival of the first command computed after it (its stamp is later than the call).

Both include the wait for the next command tick (up to one period, 10 ms at 100 Hz).

    .venv/bin/python benchmarks/robot_bench.py [--quick]
"""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from cinegen_app.kinematics import Kinematics  # noqa: E402
from cinegen_app.raff.parser import load_raff  # noqa: E402
from cinegen_app.robot.drivers.zenoh_driver import ZenohDriver, command_key, open_session  # noqa: E402
from cinegen_app.robot.limits import joint_limits  # noqa: E402
from cinegen_app.robot.link import LINK_OK, RobotLink  # noqa: E402


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _pct(x, p):
    return float(np.percentile(np.asarray(x), p)) * 1000.0


def run(quick: bool = False) -> str:
    return "\n".join([run_app(quick), run_link(quick)])


def _robot_sim(ep: str):
    env = dict(os.environ, PYTHONPATH=str(REPO), NUMBA_NUM_THREADS="1")
    return subprocess.Popen([sys.executable, "-m", "cinegen_app.cli", "robot-sim", str(REPO / "robots" / "panda.raff"),
                             "--latency", "0.0", "--zenoh-listen", ep], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)


def run_app(quick: bool = False) -> str:
    """Gizmo drag update (headless client) -> first moved command on the key, through the real app."""
    import json

    from cinegen_app.client import Client
    from cinegen_app.testing import ServerProcess

    ep = f"tcp/127.0.0.1:{_free_port()}"
    sim = _robot_sim(ep)
    msgs: list[tuple[float, float, list]] = []  # (arrival, stamp, position)
    lock = threading.Lock()

    def on_cmd(sample):
        t = time.time()
        m = json.loads(sample.payload.to_bytes())
        with lock:
            msgs.append((t, m["stamp"], m["position"]))

    rec = open_session(connect=[ep])
    sub = rec.declare_subscriber(command_key("panda"), on_cmd)
    lat, n = [], 30 if quick else 150
    try:
        with ServerProcess([REPO / "robots" / "panda.raff"], cwd=REPO,
                           extra_args=["--driver", "zenoh", "--zenoh-connect", ep]) as srv, \
                Client.connect(srv.url) as c:
            c.wait_for_scene()
            c.wait_for(lambda: any("link ok" in t for t in c.gui_texts()), timeout=30)
            c.set_value("Enable motion", True)
            c.wait_for(lambda: any("motion enabled" in t for t in c.gui_texts()), timeout=5)
            g = "/robots/panda/gizmos/8"
            pose = c.pose(g)
            c.drag_start(g)
            for i in range(n):
                _wait_still(msgs, lock)
                pose = pose.copy()
                pose[1, 3] += 0.001 if (i // 20) % 2 == 0 else -0.001
                with lock:
                    k = len(msgs)
                    last = msgs[-1][2]
                t0 = time.time()
                c.drag_update(g, pose)
                t_end = time.monotonic() + 2.0
                while time.monotonic() < t_end:
                    with lock:
                        moved = next((m for m in msgs[k:] if m[2] != last), None)
                    if moved is not None:
                        lat.append(moved[0] - t0)
                        break
                    time.sleep(0.0005)
            c.drag_end(g)
            c.press("Stop")
            time.sleep(0.3)
    finally:
        sub.undeclare()
        rec.close()
        sim.terminate()
        sim.wait(timeout=10)
    with lock:
        stamps = np.array(sorted(s for _, s, _ in msgs))
    dts = np.diff(stamps)
    return "\n".join([
        "robot link through the app (cinegen serve --driver zenoh + robot-sim, loopback, 100 Hz)",
        f"  gizmo drag update -> moved command on the key: median {_pct(lat, 50):.2f} ms, p95 {_pct(lat, 95):.2f} ms "
        f"({len(lat)} of {n} updates)",
        f"  command interval: median {_pct(dts, 50):.2f} ms, p5 {_pct(dts, 5):.2f}, p95 {_pct(dts, 95):.2f}, "
        f"max {dts.max() * 1000:.2f} ms, std {dts.std() * 1000:.3f} ms ({len(dts)} intervals)",
    ])


def _wait_still(msgs, lock, quiet: int = 5, timeout: float = 3.0) -> None:
    """Until the last `quiet` commands have one position (the robot stands still)."""
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        with lock:
            tail = [m[2] for m in msgs[-quiet:]]
        if len(tail) == quiet and all(p == tail[0] for p in tail):
            return
        time.sleep(0.005)


def run_link(quick: bool = False) -> str:
    doc = load_raff(REPO / "robots" / "panda.raff")
    robot = doc.robots["panda"]
    kin = Kinematics(robot)
    limits = joint_limits(robot, kin)
    ep = f"tcp/127.0.0.1:{_free_port()}"
    sim = _robot_sim(ep)
    arrivals: list[tuple[float, float]] = []  # (arrival time, stamp)
    lock = threading.Lock()
    import json

    def on_cmd(sample):
        t = time.time()
        stamp = json.loads(sample.payload.to_bytes())["stamp"]
        with lock:
            arrivals.append((t, stamp))

    rec = open_session(connect=[ep])
    sub = rec.declare_subscriber(command_key("panda"), on_cmd)
    link = RobotLink(ZenohDriver("panda", limits.names, limits.lower, limits.upper, connect=[ep]), limits)
    link.start()
    try:
        t_end = time.monotonic() + 30
        while link.link != LINK_OK:
            if time.monotonic() > t_end:
                raise RuntimeError("robot-sim did not answer within 30 s")
            time.sleep(0.01)
        q0 = link.initial_q()
        link.enable()
        n = 60 if quick else 300
        rng = np.random.default_rng(0)
        sets = []
        for i in range(n):
            time.sleep(rng.uniform(0.02, 0.05))  # not in phase with the 100 Hz tick
            t = time.time()
            link.set_target(q0 + np.radians(2.0) * np.sin(i / 10.0))
            sets.append(t)
        time.sleep(0.1)
    finally:
        link.stop()
        time.sleep(0.3)
        link.close()
        sub.undeclare()
        rec.close()
        sim.terminate()
        sim.wait(timeout=10)
    with lock:
        arr = sorted(arrivals, key=lambda a: a[1])
    stamps = np.array([s for _, s in arr])
    times = np.array([t for t, _ in arr])
    lat = []
    for t in sets:
        k = np.searchsorted(stamps, t)
        if k < len(stamps):
            lat.append(times[k] - t)
    wire = times - stamps
    dts = np.diff(stamps)
    rows = [
        "robot link alone (Panda, zenoh loopback, robot-sim process, 100 Hz command rate)",
        f"  set_target -> command on key: median {_pct(lat, 50):.2f} ms, p95 {_pct(lat, 95):.2f} ms "
        f"({len(lat)} targets)",
        f"  publish -> receive on the key: median {_pct(wire, 50):.2f} ms, p95 {_pct(wire, 95):.2f} ms",
        f"  command interval: median {_pct(dts, 50):.2f} ms, p5 {_pct(dts, 5):.2f}, p95 {_pct(dts, 95):.2f}, "
        f"max {dts.max() * 1000:.2f} ms, std {dts.std() * 1000:.3f} ms ({len(dts)} intervals)",
    ]
    return "\n".join(rows)


if __name__ == "__main__":
    print(run(quick="--quick" in sys.argv))
