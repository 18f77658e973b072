"""Robot-link benchmark: set_target -> command message on the Zenoh key (median, p95), command-rate jitter.

`cinegen robot-sim` runs as a real process on loopback (scouting off); the app side is a RobotLink
with a ZenohDriver at 100 Hz; a third session records the command key. The latency counts from
`RobotLink.set_target` to the arrival of the first command computed after it (its stamp is later
than the call), so it includes the wait for the next command tick (up to one period).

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
    doc = load_raff(REPO / "robots" / "panda.raff")
    robot = doc.robots["panda"]
    kin = Kinematics(robot)
    limits = joint_limits(robot, kin)
    ep = f"tcp/127.0.0.1:{_free_port()}"
    env = dict(os.environ, PYTHONPATH=str(REPO), NUMBA_NUM_THREADS="1")
    sim = subprocess.Popen([sys.executable, "-m", "cinegen_app.cli", "robot-sim", str(REPO / "robots" / "panda.raff"),
                            "--latency", "0.0", "--zenoh-listen", ep], env=env,
                           stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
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
        "robot link (Panda, zenoh loopback, robot-sim process, 100 Hz command rate)",
        f"  set_target -> command on key: median {_pct(lat, 50):.2f} ms, p95 {_pct(lat, 95):.2f} ms "
        f"({len(lat)} targets)",
        f"  publish -> receive on the key: median {_pct(wire, 50):.2f} ms, p95 {_pct(wire, 95):.2f} ms",
        f"  command interval: median {_pct(dts, 50):.2f} ms, p5 {_pct(dts, 5):.2f}, p95 {_pct(dts, 95):.2f}, "
        f"max {dts.max() * 1000:.2f} ms, std {dts.std() * 1000:.3f} ms ({len(dts)} intervals)",
    ]
    return "\n".join(rows)


if __name__ == "__main__":
    print(run(quick="--quick" in sys.argv))
