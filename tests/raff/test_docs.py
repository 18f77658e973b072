"""The ```raff examples in docs/raff.md are real files.

Truth: the text of docs/raff.md; for the four-bar, the closed-form
Khalil–Kleinfinger transform (docs/raff.md) computed with numpy (tests/truth.py): the two cut
frames must coincide in the home configuration.
"""

import re
from pathlib import Path

import numpy as np
import pytest

import truth

from cinegen_app import parse_raff, write_raff
from cinegen_app.raff.check import mobility

DOC = Path(__file__).resolve().parents[2] / "docs" / "raff.md"
BLOCKS = re.findall(r"```raff\n(.*?)```", DOC.read_text(), re.S)


def test_there_are_three_examples():
    assert len(BLOCKS) == 3


@pytest.mark.parametrize("i", range(len(BLOCKS)))
def test_example_parses_and_round_trips(i):
    doc = parse_raff(BLOCKS[i])
    assert doc.robots
    assert parse_raff(write_raff(doc)) == doc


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
