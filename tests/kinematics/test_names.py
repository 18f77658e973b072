"""Joint and node names of a Kinematics: joint_names in q order, node_id of a node name."""

from __future__ import annotations

import pytest
from kinfixtures import gripper

from cinegen_app.kinematics import Kinematics, KinematicsError
from cinegen_app.model import Link


def test_names():
    """Truth: the names written in the model: joint names in q order (default joint<id>),
    node ids of node names, a KeyError naming an unknown one."""
    robot = gripper()
    robot.base.name = "base_link"
    robot.links[5] = Link(id=5, pred=4)
    kin = Kinematics(robot)
    assert kin.joints == [1, 2, 5, 3]  # depth first, children by id
    assert kin.joint_names == ["wrist", "finger_a_joint", "joint5", "finger_b_joint"]
    assert [kin.node_id(n) for n in ("base_link", "finger_a", "finger_b", "tip_a")] == [0, 2, 3, 4]
    with pytest.raises(KeyError, match="no node named 'palm'"):
        kin.node_id("palm")
    robot.frames[4].name = "finger_a"
    with pytest.raises(KinematicsError, match="node name 'finger_a'"):
        Kinematics(robot)
