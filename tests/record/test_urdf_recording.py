"""A URDF robot's recording: the URDF text is attached and `load_document` rebuilds the robot from it.

Truth: the robot loaded from the file on disk (`loading.load_robot`): same joint names, same
link poses (cinegen's FK of both models, and tests/truth.py's independent Khalil-Kleinfinger
product of the rebuilt one) at a random joint vector.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

import truth
from cinegen_app.kinematics import Kinematics
from cinegen_app.loading import load_robot
from cinegen_app.record.reader import open_recording
from cinegen_app.record.session import SessionRecorder

URDF = Path(__file__).resolve().parents[1] / "urdf" / "data" / "delta_tree.urdf"


def test_urdf_robot_is_attached_and_rebuilt(tmp_path):
    doc = load_robot(URDF)
    robot = next(iter(doc.robots.values()))
    kin = Kinematics(robot)
    q = kin.home() + np.random.default_rng(3).uniform(-0.3, 0.3, len(kin.joints))
    s = SessionRecorder(tmp_path)
    s.add_robot(robot.name, robot, path=URDF)
    path = s.start()
    s.on_step(robot.name, q)
    s.stop()
    rec = open_recording(path)
    src = rec.robots[robot.name]
    assert src.filename == URDF.name and src.text == URDF.read_text()
    again = rec.load_document(robot.name)
    robot2 = again.robots.get(robot.name) or next(iter(again.robots.values()))
    kin2 = Kinematics(robot2)
    names = [robot2.node(j).joint_name for j in kin2.joints]
    assert names == rec.series(robot.name).names
    q2 = rec.series(robot.name).position[-1]
    p1, p2 = kin.forward(q), kin2.forward(q2)
    ref = truth.fk(robot2, dict(zip(kin2.joints, q2)))
    for nid in p1:
        np.testing.assert_allclose(p2[nid], p1[nid], atol=1e-12)
        np.testing.assert_allclose(ref[nid], p1[nid], atol=1e-9)
