"""URDF → Document → URDF keeps every link pose and limit; RAFF → URDF; include; xacro; the CLI commands."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from cinegen_app import RaffError, load_robot
from cinegen_app.cli import main as cli
from cinegen_app.kinematics.tree import Kinematics
from cinegen_app.raff.parser import load_raff
from cinegen_app.urdf.export import document_to_urdf
from cinegen_app.urdf.converting import node_names
from cinegen_app.urdf.include import merge_urdf_tree
from cinegen_app.model import Robot

from .conftest import DATA, joint_values, poses_by_name, random_q, write

ROOT = Path(__file__).resolve().parents[2]


def round_trip(path: Path, tmp_path: Path, configurations: int = 10):
    doc = load_robot(path)
    robot = next(iter(doc.robots.values()))
    text, warnings = document_to_urdf(doc, folder=tmp_path)
    back_doc = load_robot(write(tmp_path, text, "back.urdf"))
    back = next(iter(back_doc.robots.values()))
    k1, k2 = Kinematics(robot), Kinematics(back)
    lim1 = {lk.joint_name: (lk.joint, lk.limits, lk.velocity) for lk in robot.links.values() if lk.movable}
    lim2 = {lk.joint_name: (lk.joint, lk.limits, lk.velocity) for lk in back.links.values() if lk.movable}
    assert lim1 == lim2
    mim = {lk.joint_name: (robot.links[lk.mimic.master].joint_name, lk.mimic.multiplier, lk.mimic.offset)
           for lk in robot.links.values() if lk.mimic}
    assert mim == {lk.joint_name: (back.links[lk.mimic.master].joint_name, lk.mimic.multiplier, lk.mimic.offset)
                   for lk in back.links.values() if lk.mimic}
    rng = np.random.default_rng(1)
    for _ in range(configurations):
        q1 = random_q(robot, k1, rng)
        values = joint_values(robot, k1, q1)
        q2 = np.array([values[back.links[j].joint_name] for j in k2.joints])
        p1, p2 = poses_by_name(robot, k1, q1), poses_by_name(back, k2, q2)
        assert set(p1) <= set(p2)
        for name in p1:
            np.testing.assert_allclose(p2[name], p1[name], atol=1e-9, rtol=0, err_msg=name)
    return doc, back_doc, text, warnings


@pytest.mark.parametrize("name", ["shapes.urdf", "delta_tree.urdf"])
def test_round_trip_of_local_urdfs_keeps_links_poses_limits_and_mimic(tmp_path, name):
    doc, back_doc, text, warnings = round_trip(DATA / name, tmp_path)
    first = next(iter(doc.robots.values()))
    assert next(iter(back_doc.robots.values())).base.name == first.base.name
    written = set(re.findall(r'link name="([^"]+)"', text))
    assert written == set(node_names(first))  # the same links, no extra ones
    assert all("velocity" in w for w in warnings)  # nothing dropped (delta_tree has no speed limits)


@pytest.mark.parametrize("rel", ["panda_description/urdf/panda.urdf", "ur_description/urdf/ur5_robot.urdf"])
def test_round_trip_of_panda_and_ur5(erd, tmp_path, rel):
    doc, back_doc, text, _ = round_trip(erd / rel, tmp_path)
    back = next(iter(back_doc.robots.values()))
    # meshes are referenced (relative to the written file) and still resolve
    assert all(v.filename.is_file() for n in [back.base, *back.links.values(), *back.frames.values()] for v in n.visuals)


def test_raff_robot_exports_with_loops_and_sensors_dropped_by_name(tmp_path):
    doc = load_raff(ROOT / "robots" / "minidelta.raff")
    text, warnings = document_to_urdf(doc, folder=tmp_path)
    assert any("loop constraint 15-32 (rigid) dropped" in w for w in warnings)
    assert any("loop constraint 25-33 (rigid) dropped" in w for w in warnings)
    assert any("sensor constraint on node 30" in w for w in warnings)
    back = next(iter(load_robot(write(tmp_path, text, "md.urdf")).robots.values()))
    robot = doc.robots["minidelta"]
    k1, k2 = Kinematics(robot), Kinematics(back)
    q = np.random.default_rng(3).uniform(-1, 1, k1.n)
    P1, P2 = k1.forward(q), poses_by_name(back, k2, [q[k1.joint_index[int(back.links[j].joint_name[5:])]]
                                                      for j in k2.joints])
    for nid, T in P1.items():
        np.testing.assert_allclose(P2["base" if nid == 0 else f"node{nid}"], T, atol=1e-9)


def test_document_with_several_robots_needs_a_choice():
    import copy

    doc = load_raff(ROOT / "robots" / "puma560.raff")
    other = copy.deepcopy(next(iter(doc.robots.values())))
    other.name = "second"
    doc.robots["second"] = other
    with pytest.raises(ValueError, match="--robot"):
        document_to_urdf(doc)
    text, warnings = document_to_urdf(doc, robot="second")
    assert 'robot name="second"' in text and any("other robots not written" in w for w in warnings)


def test_merge_urdf_tree_fills_the_robot_and_names(tmp_path):
    robot = Robot(name="delta")
    tree = merge_urdf_tree(robot, "delta_tree.urdf", 3, source="d.raff", base_dir=DATA)
    assert robot.name == "delta" and robot.base.name == "base"
    assert tree.nodes["platform"] in robot.frames or tree.nodes["platform"] in robot.links
    assert robot.links[tree.joints["arm2_motor"]].actuated
    assert {"arm1_wrist", "platform_arm2", "platform_arm3"} <= set(tree.nodes)
    with pytest.raises(RaffError) as info:
        merge_urdf_tree(Robot(name="x"), "missing.urdf", 7, source="d.raff", base_dir=tmp_path)
    assert (info.value.source, info.value.line) == ("d.raff", 7)
    with pytest.raises(RaffError, match="cannot also define links"):
        merge_urdf_tree(robot, "delta_tree.urdf", 3, source="d.raff", base_dir=DATA)


def delta_closes_like_the_closed_form(robot):
    """Lock the motors at three angles, close the loops, compare the platform with the closed form."""
    import math
    import sys

    sys.path.insert(0, str(ROOT / "tests"))
    import truth
    from cinegen_app.kinematics.solver import Solver

    kin = Kinematics(robot)
    home = load_raff(ROOT / "robots" / "minidelta.raff").robots["minidelta"]  # same joint order, a close start
    q0 = np.array([home.links[j].theta for j in Kinematics(home).joints])
    motors = [j for j in kin.joints if robot.links[j].joint_name.endswith("_motor")]
    R, rp, La, Lb = 0.132011139050208, 0.0331976404784035, 0.112, 0.232
    phis = [math.radians(a) for a in (-90, 30, 150)]
    for deg in ((36.0678153278369,) * 3, (30.0, 40.0, 35.0), (20.0, 50.0, 45.0)):
        th = np.radians(deg)
        res = Solver(kin).solve(q0, targets={}, locked=dict(zip(motors, th)), secondary=False)
        assert res.status == "converged"
        assert kin.loop_error(res.q) < 1e-9
        platform = poses_by_name(robot, kin, res.q)["platform"][:3, 3]
        np.testing.assert_allclose(platform, truth.delta_fk(th, R, rp, La, Lb, phis), atol=1e-9)


def test_delta_cut_urdf_tree_with_loops_added_closes_like_the_closed_form():
    from cinegen_app.model import LoopConstraint

    robot = Robot(name="delta")
    tree = merge_urdf_tree(robot, DATA / "delta_tree.urdf")
    for k in (2, 3):
        robot.loops.append(LoopConstraint(tree.nodes[f"arm{k}_wrist"], tree.nodes[f"platform_arm{k}"], "rigid"))
    delta_closes_like_the_closed_form(robot)


def test_delta_from_raff_urdf_include_closes_its_loops_like_the_closed_form(tmp_path):
    raff = write(tmp_path, f'''RAFF delta
robot delta {{
  urdf "{DATA / 'delta_tree.urdf'}"
  constraint {{ link "arm2_wrist" link "platform_arm2" kind rigid }}
  constraint {{ link "arm3_wrist" link "platform_arm3" kind rigid }}
}}
''', "delta.raff")
    delta_closes_like_the_closed_form(load_robot(raff).robots["delta"])


XACRO = """<?xml version="1.0"?>
<robot xmlns:xacro="http://www.ros.org/wiki/xacro" name="xa">
  <xacro:arg name="reach" default="0.5"/>
  <xacro:property name="reach" value="$(arg reach)"/>
  <link name="a"/><link name="b"/>
  <joint name="j" type="continuous"><parent link="a"/><child link="b"/>
    <origin xyz="${reach} 0 0"/><axis xyz="0 0 1"/></joint>
</robot>"""


def test_xacro_with_arguments(tmp_path):
    path = write(tmp_path, XACRO, "arm.xacro")
    for args, x in ((None, 0.5), ({"reach": "0.25"}, 0.25)):
        robot = load_robot(path, args).robots["xa"]
        kin = Kinematics(robot)
        assert poses_by_name(robot, kin, [0.3])["b"][0, 3] == pytest.approx(x, abs=1e-12)


def test_cli_check_import_export(tmp_path, capsys):
    xa = write(tmp_path, XACRO, "arm.xacro")
    assert cli(["check", str(DATA / "shapes.urdf"), str(xa), "--xacro-arg", "reach:=0.3"]) == 0
    out = capsys.readouterr().out
    assert "shapes.urdf: ok" in out and "robot shapes" in out and "arm.xacro: ok" in out
    assert cli(["check", str(write(tmp_path, "<robot>", "bad.urdf"))]) == 1
    assert "bad.urdf:1:" in capsys.readouterr().err
    raff = tmp_path / "shapes.raff"
    assert cli(["import", str(DATA / "shapes.urdf"), "-o", str(raff)]) == 0
    assert next(iter(load_raff(raff).robots.values())).links  # RAFF that parses
    urdf = tmp_path / "md.urdf"
    assert cli(["export", str(ROOT / "robots" / "minidelta.raff"), "-o", str(urdf)]) == 0
    assert "loop constraint 15-32 (rigid) dropped" in capsys.readouterr().err
    assert load_robot(urdf).robots["minidelta"].links
    assert cli(["export", str(tmp_path / "take.mcap")]) == 2
    assert cli(["import", str(xa), "--xacro-arg", "oops"]) == 1


def test_round_trip_through_raff_text_keeps_names_poses_and_limits(tmp_path):
    from cinegen_app import parse_raff, write_raff

    raff = write_raff(load_robot(DATA / "shapes.urdf"))
    doc = parse_raff(raff, "shapes.raff", base_dir=DATA)
    (tmp_path / "via.raff").write_text(raff)
    text, _ = document_to_urdf(doc, folder=tmp_path)
    via = write(tmp_path, text, "via.urdf")
    round_trip(via, tmp_path)  # the URDF written from RAFF is self-consistent...
    original = load_robot(DATA / "shapes.urdf").robots["shapes"]
    back = next(iter(load_robot(via).robots.values()))
    k1, k2 = Kinematics(original), Kinematics(back)
    q1 = random_q(original, k1, np.random.default_rng(5))
    values = joint_values(original, k1, q1)
    q2 = np.array([values[back.links[j].joint_name] for j in k2.joints])  # ...and keeps the joint names
    p1, p2 = poses_by_name(original, k1, q1), poses_by_name(back, k2, q2)
    for name in p1:
        np.testing.assert_allclose(p2[name], p1[name], atol=1e-9, rtol=0, err_msg=name)


@pytest.mark.parametrize("source", ["shapes", "panda"])
def test_imported_raff_text_keeps_every_node_pose_and_limit(erd, source):
    from cinegen_app import parse_raff, write_raff

    path = DATA / "shapes.urdf" if source == "shapes" else erd / "panda_description/urdf/panda.urdf"
    doc = load_robot(path)
    again = parse_raff(write_raff(doc), "imported.raff")
    r1, r2 = next(iter(doc.robots.values())), next(iter(again.robots.values()))
    k1, k2 = Kinematics(r1), Kinematics(r2)
    assert k1.joints == k2.joints
    np.testing.assert_array_equal(k1.limits, k2.limits)
    q = random_q(r1, k1, np.random.default_rng(2))
    P1, P2 = k1.forward(q), k2.forward(q)
    for nid in P1:
        np.testing.assert_allclose(P2[nid], P1[nid], atol=1e-12, rtol=0)
