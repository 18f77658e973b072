"""FK of every URDF link of real robots (Panda, UR5 from example-robot-data) against yourdfpy, to 1e-9 m."""

from __future__ import annotations

import numpy as np
import pytest
import yourdfpy

from cinegen_app import load_robot
from cinegen_app.kinematics.tree import Kinematics
from missing import skip_or_fail

from .conftest import DATA, joint_values, poses_by_name, random_q

ROBOTS = ["panda_description/urdf/panda.urdf", "ur_description/urdf/ur5_robot.urdf",
          "ur_description/urdf/ur5_gripper.urdf"]


def compare_with_yourdfpy(path, configurations: int = 25, seed: int = 0) -> int:
    doc = load_robot(path)
    robot = next(iter(doc.robots.values()))
    kin = Kinematics(robot)
    ref = yourdfpy.URDF.load(str(path), load_meshes=False, build_collision_scene_graph=False,
                             load_collision_meshes=False)
    assert set(poses_by_name(robot, kin, kin.home())) == set(ref.link_map), "every URDF link is a named node"
    rng = np.random.default_rng(seed)
    for _ in range(configurations):
        q = random_q(robot, kin, rng)
        values = joint_values(robot, kin, q)
        ref.update_cfg({n: values[n] for n in ref.actuated_joint_names})
        for name, pose in poses_by_name(robot, kin, q).items():
            np.testing.assert_allclose(pose, ref.get_transform(name, ref.base_link), atol=1e-9, rtol=0,
                                       err_msg=f"{path}: link {name}")
    return len(ref.link_map)


@pytest.mark.parametrize("rel", ROBOTS)
def test_every_link_matches_yourdfpy_over_random_configurations(erd, rel):
    assert compare_with_yourdfpy(erd / rel) > 8


def test_root_is_node_zero_and_joint_order_is_depth_first(erd):
    robot = next(iter(load_robot(erd / ROBOTS[0]).robots.values()))
    kin = Kinematics(robot)
    assert robot.base.name == "panda_link0"
    names = [robot.links[j].joint_name for j in kin.joints]
    assert names == [f"panda_joint{i}" for i in range(1, 8)] + ["panda_finger_joint1", "panda_finger_joint2"]


def test_panda_limits_velocities_and_mimic(erd):
    robot = next(iter(load_robot(erd / ROBOTS[0]).robots.values()))
    by_name = {lk.joint_name: lk for lk in robot.links.values()}
    assert by_name["panda_joint4"].limits == (-3.0718, -0.0698)
    assert by_name["panda_joint1"].velocity == 2.175
    m = by_name["panda_finger_joint2"].mimic
    assert m is not None and robot.links[m.master].joint_name == "panda_finger_joint1"
    assert (m.multiplier, m.offset) == (1.0, 0.0)
    assert not by_name["panda_finger_joint2"].actuated and by_name["panda_finger_joint1"].actuated


@pytest.mark.parametrize("name", ["delta_tree.urdf", "shapes.urdf"])
def test_local_files_match_yourdfpy(name):
    compare_with_yourdfpy(DATA / name, configurations=10)


@pytest.mark.parametrize("rel", ROBOTS[:2])
def test_every_link_matches_pinocchio(erd, rel):
    try:
        import pinocchio as pin
    except ImportError:
        skip_or_fail("pinocchio is not installed (pip install 'cinegen_app[reference]'): the second "
                     "reference NOT run")
    from cinegen_app.urdf.converting import node_names

    model = pin.buildModelFromUrdf(str(erd / rel))
    data = model.createData()
    robot = next(iter(load_robot(erd / rel).robots.values()))
    kin = Kinematics(robot)
    rng = np.random.default_rng(7)
    for _ in range(10):
        q = random_q(robot, kin, rng)
        values = joint_values(robot, kin, q)
        qp = np.zeros(model.nq)
        for i in range(1, model.njoints):
            qp[model.joints[i].idx_q] = values[model.names[i]]
        pin.framesForwardKinematics(model, data, qp)
        P = kin.forward(q)
        for name, nid in node_names(robot).items():
            ref = data.oMf[model.getFrameId(name)].homogeneous
            np.testing.assert_allclose(P[nid], ref, atol=1e-9, rtol=0, err_msg=f"{rel}: link {name}")
