"""Undo with a robot link enabled (in process, `sim` driver, the Panda): the commanded robot goes
back to the pose before a 10 mm jog step through the link's shaper, within the joint velocity
limits, and the measured robot follows.

Truths: every command the link sends (recorded at the driver: its stamps, positions and
velocities), the joint limits of robots/panda.raff (`joint_limits`), the forward kinematics."""

from __future__ import annotations

import threading
from argparse import Namespace
from pathlib import Path

import numpy as np
import viser

import polling
from cinegen_app import load_raff
from cinegen_app.kinematics import Kinematics
from cinegen_app.robot import joint_limits, make_link
from cinegen_app.scene.app import App, Source

PANDA = Path(__file__).resolve().parents[2] / "robots" / "panda.raff"
START = np.radians([10.0, -20.0, 5.0, -110.0, 0.0, 95.0, 30.0])


def test_undo_moves_the_commanded_robot_back_through_the_shaper():
    doc = load_raff(PANDA)
    robot = doc.robots["panda"]
    kin = Kinematics(robot)
    limits = joint_limits(robot, kin)
    link = make_link(Namespace(driver="sim", latency=0.02, command_rate=100.0), "panda", limits, initial=START)
    sent: list[tuple[float, np.ndarray, np.ndarray]] = []
    lock = threading.Lock()
    send = link.driver.send

    def recording_send(stamp, names, position, velocity):
        with lock:
            sent.append((float(stamp), np.array(position, dtype=float), np.array(velocity, dtype=float)))
        send(stamp, names, position, velocity)

    link.driver.send = recording_send
    link.start()
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    app = App(server, [Source("panda.raff", PANDA, doc)], rate=500, watch=False, links={"panda": link})
    try:
        r = app.robots[0]
        polling.wait_until(lambda: link.link == "ok", 10, "link ok")
        polling.wait_until(lambda: np.abs(r.engine.q - START).max() < np.radians(0.5), 10,
                           "engine at the measured joints")
        polling.wait_until(lambda: getattr(r.engine.last_result, "status", None) == "converged", 10, "at rest")
        assert link.enable(True)
        q0 = r.engine.q
        app.history.clear()
        app.jogger.frame, app.jogger.step_label = "world", "10 mm / 10°"
        assert app.jogger.step("Z", +1)
        polling.wait_until(lambda: np.linalg.norm(kin.forward(r.engine.q)[8][:3, 3]
                                                  - kin.forward(q0)[8][:3, 3] - [0, 0, 0.01]) < 5e-5,
                           10, "10 mm up")
        polling.wait_until(lambda: np.abs(link.status().measured - r.engine.q).max() < np.radians(0.05), 10,
                           "the robot arrived")
        with lock:
            k = len(sent)
        assert app.history.undo()
        polling.wait_until(lambda: np.linalg.norm(kin.forward(r.engine.q)[8][:3, 3] - kin.forward(q0)[8][:3, 3]) < 1e-4,
                           5, "engine back")
        # (the redundant arm may then move in its null space: the flange's pose is what is restored)
        flange0 = kin.forward(q0)[8]
        polling.wait_until(lambda: np.linalg.norm(kin.forward(link.status().measured)[8][:3, 3] - flange0[:3, 3]) < 1e-4,
                           10, "the measured flange back where it was before the step")
        with lock:
            back = sent[k:]
        assert len(back) > 3
        vmax = limits.vmax
        for (t0, p0, _), (t1, p1, v1) in zip(back, back[1:]):
            assert np.all(np.abs(v1) <= vmax * (1 + 1e-9))
            assert np.all(np.abs(p1 - p0) <= vmax * (t1 - t0) * (1 + 1e-6) + 1e-12)
        T = kin.forward(back[-1][1])[8]  # the last command
        assert np.linalg.norm(T[:3, 3] - flange0[:3, 3]) < 1e-4  # within 0.1 mm
        assert np.linalg.norm(T[:3, :3] - flange0[:3, :3]) < 1e-3
    finally:
        link.stop_and_close()
        app.close()
        server.stop()
