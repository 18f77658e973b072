"""The library of URDF robots (cinegen_app.urdf.library): every loadable file of example-robot-data
has a name and a group, loads with its gizmos, and `python -m cinegen_app.urdf.library NAME` finds it.

Truths: the files on disk (the table covers each one that loads, test_every_library_urdf.REFUSED
aside), pinocchio's joint tree (a robot gets gizmos exactly when it has a chain of two joints or
more), the link names each file declares (a Panda's tool frame, an A1's four feet), and URDF
trees written here whose ends are known by construction.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from cinegen_app.kinematics.tree import Kinematics
from cinegen_app.urdf import library
from cinegen_app.urdf.converting import load_urdf, node_names
from cinegen_app.urdf.ends import end_nodes

from .conftest import need_robots, write
from .test_every_library_urdf import REFUSED, _files, _pinocchio


def gizmo_links(doc) -> list[str]:
    robot = next(iter(doc.robots.values()))
    by_id = {nid: name for name, nid in node_names(robot).items()}
    return [by_id[sc.node] for sc in robot.sensor_constraints]


def test_the_table_covers_every_file_that_loads_once():
    root = need_robots()
    paths = [entry.path for entry in library.LIBRARY.values()]
    assert len(paths) == len(set(paths)), "a file has one name"
    assert set(paths) == set(_files()) - set(REFUSED)
    assert {entry.group for entry in library.LIBRARY.values()} == set(library.GROUPS)
    assert library.installed() == sorted(library.LIBRARY)
    order = library.installed_by_group()
    groups = [library.LIBRARY[n].group for n in order]
    assert groups == sorted(groups, key=library.GROUPS.index), "the dropdown order goes group by group"
    assert all(" " not in n and library.library_name(f"{n}-urdf") == n for n in order)
    assert all((root / library.LIBRARY[n].path).is_file() for n in order)


@pytest.mark.parametrize("name", sorted(library.LIBRARY))
def test_each_library_robot_loads_with_a_gizmo_on_each_end(name, capsys):
    root = need_robots()
    pin = _pinocchio()
    assert library.main([f"{name}-urdf"]) == 0  # what `make run ROBOT=NAME-urdf` checks first
    assert Path(capsys.readouterr().out.strip()) == root / library.LIBRARY[name].path
    doc = library.load_library_robot(name)
    robot = next(iter(doc.robots.values()))
    Kinematics(robot).home()
    links = gizmo_links(doc)
    nodes = [sc.node for sc in robot.sensor_constraints]
    assert len(set(nodes)) == len(nodes)
    assert sorted(doc.sensors) == list(range(1, len(nodes) + 1))
    assert [sc.sensors for sc in robot.sensor_constraints] == [(0, k) for k in range(1, len(nodes) + 1)]
    assert all(doc.sensors[k].device == "gizmo" for k in doc.sensors)
    wanted = library.LIBRARY[name].gizmos
    if wanted:
        assert links == list(wanted)
    model = pin.buildModelFromUrdf(str(root / library.LIBRARY[name].path))
    depth = [0] * model.njoints  # joints from the universe, by pinocchio's tree
    for i in range(1, model.njoints):
        depth[i] = depth[model.parents[i]] + (0 if model.joints[i].shortname() == "JointModelFreeFlyer" else 1)
    assert bool(nodes) == (max(depth) >= 2), f"{name}: gizmos {links}, deepest chain {max(depth)} joints"
    for node in nodes:  # no gizmo drives the base, none hangs below another
        chain, n = [], node
        while n != 0:
            n = robot.node(n).pred
            chain.append(n)
        assert not set(chain) & set(nodes), f"{name}: {links}"
        assert any(robot.links.get(c) is not None and robot.links[c].movable for c in [node, *chain])


KNOWN_ENDS = {  # name: the links its gizmos must drive (read from each file's link names)
    "panda": ["panda_hand_tcp"],
    "ur5": ["tool0"],
    "xarm7": ["link_eef"],
    "kinova": ["j2s6s200_end_effector"],
    "a1": ["FR_foot", "FL_foot", "RR_foot", "RL_foot"],
    "allegro_right_hand": ["link_3.0_tip", "link_7.0_tip", "link_11.0_tip", "link_15.0_tip"],
    "tiago": ["head_2_link", "hand_grasping_frame"],
    "pr2": ["head_tilt_link", "r_gripper_tool_frame", "l_gripper_tool_frame"],
    "talos_full": ["head_2_link", "gripper_left_base_link", "gripper_right_base_link", "left_sole_link",
                   "right_sole_link"],
    "double_pendulum": ["link2"],
    "iris": [],
}


@pytest.mark.parametrize("name", KNOWN_ENDS)
def test_the_ends_rule_finds_tool_frames_hands_and_feet(name):
    root = need_robots()
    robot = next(iter(load_urdf(root / library.LIBRARY[name].path).robots.values()))
    by_id = {nid: n for n, nid in node_names(robot).items()}
    assert [by_id[n] for n in end_nodes(robot)] == KNOWN_ENDS[name]


def _joint(name, parent, child, kind="revolute", xyz="0 0 0.1", extra=""):
    limit = '<limit lower="-1" upper="1" effort="1" velocity="1"/>' if kind != "fixed" else ""
    return (f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
            f'<origin xyz="{xyz}"/><axis xyz="0 0 1"/>{limit}{extra}</joint>\n')


def test_ends_of_trees_written_here(tmp_path):
    """An arm of three joints with a two-finger gripper and a flange: one end, on the TCP; a base
    with two wheels (one joint each) and that arm: the wheels get none; a hand at the base: one
    end per finger."""
    links = ["base", "l1", "l2", "l3", "palm", "tcp", "f1", "f2", "w1", "w2", "flange"]
    text = "".join(f'<link name="{n}"/>' for n in links)
    text += (_joint("j1", "base", "l1") + _joint("j2", "l1", "l2") + _joint("j3", "l2", "l3")
             + _joint("to_palm", "l3", "palm", "fixed") + _joint("to_tcp", "palm", "tcp", "fixed")
             + _joint("fj1", "palm", "f1", "prismatic") + _joint("fj2", "palm", "f2", "prismatic",
                                                                  extra='<mimic joint="fj1"/>')
             + _joint("wj1", "base", "w1", "continuous") + _joint("wj2", "base", "w2", "continuous")
             + _joint("to_flange", "l3", "flange", "fixed"))
    robot = next(iter(load_urdf(write(tmp_path, f'<robot name="r">{text}</robot>')).robots.values()))
    names = node_names(robot)
    assert end_nodes(robot) == [names["tcp"]]

    fingers = "".join(f'<link name="{n}"/>' for n in ["palm", "a1", "a2", "b1", "b2", "c1", "c2"])
    for f in "abc":
        fingers += _joint(f"{f}j1", "palm", f"{f}1") + _joint(f"{f}j2", f"{f}1", f"{f}2")
    hand = next(iter(load_urdf(write(tmp_path, f'<robot name="h">{fingers}</robot>', "hand.urdf"))
                     .robots.values()))
    names = node_names(hand)
    assert end_nodes(hand) == [names["a2"], names["b2"], names["c2"]]
