"""The ```raff examples in docs/raff.md are real files.

Truth: the text of docs/raff.md; for the four-bar, the closed-form
Khalil–Kleinfinger transform (docs/raff.md) computed with numpy (tests/truth.py): the two cut
frames must coincide in the home configuration.
"""

import re
import sys
import types
from pathlib import Path

import numpy as np
import pytest

import truth

from cinegen_app import Frame, Link, parse_raff, write_raff
from cinegen_app.commands.check import mobility

DOC = Path(__file__).resolve().parents[2] / "docs" / "raff.md"
BLOCKS = re.findall(r"```raff\n(.*?)```", DOC.read_text(), re.S)


def test_there_are_five_examples():
    assert len(BLOCKS) == 5


@pytest.fixture
def delta_tree(tmp_path, monkeypatch):
    """A stand-in for the URDF include: the cut tree of one Delta arm and its platform,
    with the names the docs' example refers to (the URDF reading is tested elsewhere)."""
    def merge_urdf_tree(robot, path, line):
        robot.base.name = "base_link"
        robot.links[1] = Link(id=1, pred=0, name="arm1_motor", node_name="arm1_upper")
        robot.links[2] = Link(id=2, pred=1, d=0.1, joint="revolute", node_name="arm1_lower")
        robot.frames[3] = Frame(id=3, pred=2, d=0.2, name="arm1_tip")
        robot.links[4] = Link(id=4, pred=0, joint="prismatic", node_name="platform")
        robot.frames[5] = Frame(id=5, pred=4, name="platform_1")

    module = types.ModuleType("cinegen_app.urdf.include")
    module.merge_urdf_tree = merge_urdf_tree
    monkeypatch.setitem(sys.modules, "cinegen_app.urdf", sys.modules.get("cinegen_app.urdf")
                        or types.ModuleType("cinegen_app.urdf"))
    monkeypatch.setitem(sys.modules, "cinegen_app.urdf.include", module)
    (tmp_path / "delta_tree.urdf").write_text("<robot name='delta'/>")
    return tmp_path


@pytest.mark.parametrize("i", range(len(BLOCKS)))
def test_example_parses_and_round_trips(i, delta_tree):
    doc = parse_raff(BLOCKS[i], base_dir=delta_tree)
    assert doc.robots
    assert parse_raff(write_raff(doc)) == doc


def test_urdf_example_resolves_its_names_against_the_urdf_tree(delta_tree):
    r = parse_raff(next(b for b in BLOCKS if "urdf" in b), base_dir=delta_tree).robots["delta"]
    assert r.urdf == delta_tree / "delta_tree.urdf"
    assert [(lp.a, lp.b, lp.kind) for lp in r.loops] == [(3, 5, "spherical")]
    assert [(c.node, c.sensors) for c in r.sensor_constraints] == [(4, (0, 1))]
    assert r.allowed_collisions == [(1, 0)]


def pose(robot, n):
    return np.eye(4) if n == 0 else pose(robot, robot.node(n).pred) @ truth.kk_node(robot.node(n))


def test_fourbar_example_is_closed_at_home():
    doc = parse_raff(next(b for b in BLOCKS if "FourBar" in b))
    r = doc.robots["fourbar"]
    (loop,) = r.loops
    assert loop.kind == "revolute"
    a, b = pose(r, loop.a), pose(r, loop.b)
    assert np.allclose(a[:3, 3], [0.2, 0.1, 0.0], atol=1e-12)
    assert np.allclose(a[:3, 3], b[:3, 3], atol=1e-12)
    assert np.allclose(a[:3, 2], b[:3, 2], atol=1e-12)  # z axes aligned
    assert mobility(r) == (3, 5, -2)


def test_tree_example_has_two_end_effectors():
    doc = parse_raff(next(b for b in BLOCKS if "TwoArms" in b))
    r = doc.robots["pair"]
    leaves = [n for n in list(r.links) + list(r.frames) if not r.children(n)]
    assert sorted(leaves) == [4, 14]
    assert doc.sensors[2].device == "magellan"


def test_gripper_example_names_mimic_shapes_and_obstacles():
    """The values of the gripper example, converted by hand (mm -> m, deg -> rad)."""
    doc = parse_raff(next(b for b in BLOCKS if "Gripper" in b))
    r = doc.robots["hand"]
    left, right = r.links[1], r.links[2]
    assert (left.name, left.node_name, right.name, right.node_name) == (
        "finger_joint1", "left_finger", "finger_joint2", "right_finger")
    assert (left.velocity, left.acceleration) == (0.2, 1.0)
    assert right.mimic.master == 1 and (right.mimic.multiplier, right.mimic.offset) == (1.0, 0.0)
    assert r.base.name == "hand_base" and r.frames[3].name == "tcp"
    assert [(c.kind, c.p1, c.p2, c.radius) for c in left.collision] == [
        ("capsule", (0.0, 0.0, 0.0), (0.0, 0.0, 0.05), 0.008)]
    assert r.base.collision[0].p1 == (0.0, 0.0, 0.02) and r.base.collision[0].radius == 0.04
    (table,) = doc.obstacles
    assert (table.id, table.kind, table.size, table.xyz) == (1, "box", (0.4, 0.6, 0.02), (0.5, 0.0, -0.01))
    assert [(o.id, o.kind, o.size) for o in r.obstacles] == [(2, "sphere", (0.03,)), (3, "capsule", (0.1, 0.015))]
    assert r.obstacles[1].rpy == (np.pi / 2, 0.0, 0.0)
    assert r.allowed_collisions == [(1, 2)]
    assert [(c.node, c.sensors) for c in r.sensor_constraints] == [(3, (0,))]
