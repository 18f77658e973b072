"""A URDF robot is shown by its joint and link names: the Joints table and sliders, the plots, the
robot link's joints, the recording and its CSV, `cinegen check`. Node ids only where a robot has
no names (a RAFF robot without `name`).

Truth: pinocchio reads the Baxter URDF on its own; the joint the table labels `right_s0` must be
the one pinocchio calls `right_s0`: the table's values, put into pinocchio's q by label, give
the link poses CINEGEN computes from its own q.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

from cinegen_app import load_robot
from cinegen_app.cli import main as cli
from cinegen_app.kinematics.tree import Kinematics
from cinegen_app.raff.parser import load_raff
from cinegen_app.scene.panels import formatting
from urdf_helpers import missing_robot_data

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def baxter():
    from cinegen_app.urdf.library import robots_dir

    root = robots_dir()
    if root is None:
        missing_robot_data("the Baxter joint-name tests NOT run")
    path = root / "baxter_description" / "urdf" / "baxter.urdf"
    robot = next(iter(load_robot(path).robots.values()))
    return path, robot, Kinematics(robot)


def test_the_joints_table_names_baxters_joints_as_pinocchio_does(baxter):
    import pinocchio as pin

    path, robot, kin = baxter
    rng = np.random.default_rng(7)
    q = np.array([rng.uniform(*(robot.links[j].limits or (-1.0, 1.0))) for j in kin.joints])
    for c, j in enumerate(kin.joints):  # a mimic joint follows its master, as in the engine's q
        m = robot.links[j].mimic
        if m is not None:
            q[c] = m.multiplier * q[kin.joint_index[m.master]] + m.offset
    rows = formatting.joint_rows(robot, kin.joints, q)
    labels = [r[0] for r in rows]
    assert labels[:3] == ["head_pan", "right_s0", "right_s1"] and "left_w2" in labels
    model = pin.buildModelFromUrdf(str(path))
    movable = {n for n, j in list(zip(model.names, model.joints))[1:] if j.nq > 0}  # [0]: universe
    assert set(labels) == movable  # every movable joint, by its URDF name, no id
    # the value in each row moves pinocchio's joint of that name
    qp = pin.neutral(model)
    for label, _, value, _, _ in rows:
        j = model.joints[model.getJointId(label)]
        assert j.nq == 1
        qp[j.idx_q] = value
    data = model.createData()
    pin.framesForwardKinematics(model, data, qp)
    ours = kin.forward(q)
    for link in ("right_hand_link", "left_hand_link", "head", "r_gripper_l_finger", "l_gripper_r_finger_tip"):
        T = data.oMf[model.getFrameId(link, pin.BODY)].homogeneous
        np.testing.assert_allclose(ours[kin.node_id(link)], T, atol=1e-9, err_msg=link)
    table = formatting.joint_table(rows)
    assert "| head_pan | revolute |" in table and "| right_s0 | revolute |" in table
    assert f"| {kin.joints[0]} |" not in table  # no node id (6) as a row label
    assert [formatting.slider_label(robot.links[j]) for j in kin.joints] == labels
    assert formatting.slider_label(robot.links[kin.joints[1]], "baxter: ") == "baxter: right_s0"


def test_a_raff_robot_without_names_keeps_its_ids():
    robot = load_raff(REPO / "robots" / "panda.raff").robots["panda"]
    kin = Kinematics(robot)
    rows = formatting.joint_rows(robot, kin.joints, kin.home(), locks={2})
    assert [r[0] for r in rows] == [str(j) for j in kin.joints]
    assert [r[4] for r in rows] == [j == 2 for j in kin.joints]
    assert formatting.slider_label(robot.links[2]) == "joint 2"
    assert "| 2 | revolute |" in formatting.joint_table(rows)


def test_plots_and_the_robot_link_use_the_names(baxter):
    from cinegen_app.engine import Engine
    from cinegen_app.robot.limits import joint_limits
    from cinegen_app.scene.charts.plots import EngineSource

    _, robot, kin = baxter
    names = [r[0] for r in formatting.joint_rows(robot, kin.joints, np.zeros(kin.n))]
    assert EngineSource(Engine(kin, rate=100), robot).joint_names == names
    assert joint_limits(robot, kin).names == names


def test_recording_and_csv_header_use_the_names(baxter, tmp_path):
    from cinegen_app.record.csv_export import export_csv
    from cinegen_app.record.reader import open_recording
    from cinegen_app.record.session import SessionRecorder

    path, robot, kin = baxter
    s = SessionRecorder(tmp_path)
    s.add_robot(robot.name, robot, path=path)
    mcap = s.start()
    s.on_step(robot.name, kin.home())
    s.stop()
    names = open_recording(mcap).series(robot.name).names
    assert names[:2] == ["head_pan", "right_s0"]
    out = tmp_path / "take.csv"
    assert export_csv(mcap, out) == 1
    header = next(row for row in csv.reader(out.read_text().splitlines()) if row and not row[0].startswith("#"))
    unit = {"revolute": "deg", "prismatic": "mm"}
    assert header == ["time_s"] + [f"{robot.name}/{robot.links[j].joint_name} [{unit[robot.links[j].joint]}]"
                                   for j in kin.joints]
    assert header[1:3] == ["baxter/head_pan [deg]", "baxter/right_s0 [deg]"]


def test_check_names_the_joints_and_the_mimic_pairs(baxter, capsys):
    path, _, _ = baxter
    assert cli(["check", str(path)]) == 0
    lines = [x.strip() for x in capsys.readouterr().out.splitlines()]
    assert next(x for x in lines if x.startswith("joint names:")).startswith("joint names: head_pan, right_s0, ")
    mimic = next(x for x in lines if x.startswith("mimic:"))
    assert "r_gripper_r_finger_joint = -1 * r_gripper_l_finger_joint" in mimic and "link " not in mimic
