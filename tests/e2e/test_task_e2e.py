"""`cinegen robot-sim` + `cinegen task run --driver zenoh`, real processes on loopback: the
five-waypoint pick (a blend, a line, a grasp) executed through the robot link.

Truths: the Panda's joint limits (robots/panda-table.raff, the defaults of docs/robot-link.md),
the poses and joint values written in the task, forward kinematics of every command recorded by a
third Zenoh session on `cinegen/panda/command`, and the box's pose in the task relative to the
hand's pose at the grasp.
"""

from __future__ import annotations

import json
import math
import os
import re
import subprocess
import sys
import threading

import numpy as np
import pytest

from robot_helpers import check_stream
from task_helpers import DOWN, FIVE, REPO, ROBOTS, robot

from cinegen_app.robot.drivers.zenoh_driver import open_session
from cinegen_app.tasks import parse_task
from cinegen_app.tasks.plan import plan_task
from cinegen_app.tasks.robot import pose_matrix
from cinegen_app.testing import free_port

pytestmark = pytest.mark.e2e

PANDA_TABLE = ROBOTS / "panda-table.raff"
ENV = dict(os.environ, PYTHONPATH=str(REPO), NUMBA_NUM_THREADS="1")


class Commands:
    def __init__(self, endpoint: str):
        self.session = open_session(connect=[endpoint])
        self.lock = threading.Lock()
        self.msgs: list[dict] = []
        self.sub = self.session.declare_subscriber("cinegen/panda/command", self._on)

    def _on(self, sample) -> None:
        m = json.loads(sample.payload.to_bytes())
        with self.lock:
            self.msgs.append(m)

    def close(self) -> None:
        self.sub.undeclare()
        self.session.close()


def test_five_waypoints_run_on_robot_sim_through_zenoh(tmp_path):
    panda = robot("panda-table")
    start = FIVE["waypoints"][0]["joints"]
    initial = [start[n] for n in panda.limits.names]
    task_file = tmp_path / "five.task.json"
    task_file.write_text(json.dumps(FIVE))
    ep = f"tcp/127.0.0.1:{free_port()}"
    sim = subprocess.Popen([sys.executable, "-m", "cinegen_app.cli", "robot-sim", str(PANDA_TABLE), "--latency", "0.05",
                            "--initial=" + ",".join(f"{x:g}" for x in initial), "--zenoh-listen", ep],
                           env=ENV, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    rec = None
    try:
        assert "robot-sim panda" in sim.stdout.readline()
        rec = Commands(ep)
        run = subprocess.run([sys.executable, "-m", "cinegen_app.cli", "task", "run", str(PANDA_TABLE), str(task_file),
                              "--driver", "zenoh", "--zenoh-connect", ep], env=ENV, capture_output=True, text=True,
                             timeout=180)
        assert run.returncode == 0, run.stdout + run.stderr
    finally:
        if rec is not None:
            rec.close()
        sim.terminate()
        sim.wait(timeout=10)
    out = run.stdout
    events = {m.group(2): float(m.group(1)) for m in re.finditer(r"^(\d+\.\d+) (segment: 3 down|grasp|task done)",
                                                                 out, re.M)}
    assert set(events) == {"segment: 3 down", "grasp", "task done"}, out
    msgs = sorted(rec.msgs, key=lambda m: m["stamp"])
    lim = panda.limits
    cmds = [(m["stamp"], np.array(m["position"]), np.array(m["velocity"])) for m in msgs]
    # every command within the velocity and acceleration limits (against the stamps)
    assert check_stream(cmds, lim) > 500
    stamps = np.array([c[0] for c in cmds])
    Q = np.array([c[1] for c in cmds])
    assert np.allclose(Q[0], np.radians(initial), atol=1e-9)  # the command starts where the robot is
    # the line: from the "above" pose to "down", after the blend's overlap
    plan = plan_task(parse_task(FIVE), panda, np.radians(initial))
    above = plan.trajectory.segments[1]
    z_b = panda.pose(plan.trajectory.sample([above.t1])[0][0], 9)[2, 3]
    a = pose_matrix(FIVE["waypoints"][1]["pose"]["xyz"])[:3, 3]
    b = pose_matrix(DOWN["xyz"])[:3, 3]
    on_line = (stamps >= events["segment: 3 down"]) & (stamps <= events["grasp"])
    P = np.array([panda.pose(q, 9)[:3, 3] for q in Q[on_line]])
    P = P[P[:, 2] <= z_b]
    assert len(P) > 20
    u = (b - a) / np.linalg.norm(b - a)
    dev = np.linalg.norm((P - a) - np.outer((P - a) @ u, u), axis=1)
    assert dev.max() < 1e-3, f"line deviation {dev.max() * 1000:.3f} mm"
    V = np.array([c[2] for c in cmds])
    dv = np.abs(np.diff(V, axis=0)) / np.diff(stamps)[:, None]
    print(f"\n{len(cmds)} commands: |v| at most {np.max(np.abs(V) / lim.vmax):.3f} of vmax, |dv/dt| at most "
          f"{np.max(dv / lim.amax):.3f} of amax; line deviation {dev.max() * 1e6:.3f} µm over {len(P)} commands")
    # "down" (not blended) reached within 0.1 mm / 0.1 deg: the command when the grasp happens
    k = int(np.argmin(np.abs(stamps - events["grasp"])))
    T = panda.pose(Q[k], 9)
    goal = pose_matrix(DOWN["xyz"], DOWN["rpy"])
    print(f"'down' reached within {np.linalg.norm(T[:3, 3] - goal[:3, 3]) * 1e6:.3f} µm")
    assert np.linalg.norm(T[:3, 3] - goal[:3, 3]) < 1e-4
    assert math.degrees(math.acos(np.clip((np.trace(T[:3, :3].T @ goal[:3, :3]) - 1) / 2, -1, 1))) < 0.1
    # "away" reached by the measured robot: the joints it names within 0.1 deg
    joints = json.loads(re.search(r"reached 'away': .* joints (\{.*\})", out).group(1).replace("'", '"'))
    for name, value in FIVE["waypoints"][4]["joints"].items():
        assert abs(joints[name] - value) < 0.1, (name, joints[name])
    # the box followed the tool: its pose = the hand's at the end times the grasp offset
    q_end = np.radians([joints[n] for n in lim.names])
    offset = np.linalg.inv(goal) @ pose_matrix(FIVE["objects"]["box1"]["xyz"])
    expected = (panda.pose(q_end, 9) @ offset)[:3, 3] * 1000
    box = json.loads(re.search(r"object box1 at (\[.*\]) mm", out).group(1))
    print(f"box at the end {np.round(box, 3)} mm, hand x offset {np.round(expected, 3)} mm")
    assert np.allclose(box, expected, atol=0.01)
    assert np.linalg.norm(np.array(box) - [450, 100, 321]) > 50
