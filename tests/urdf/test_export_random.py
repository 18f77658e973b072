"""Export of random CINEGEN trees (named and unnamed nodes, every joint kind) reads back with the same poses."""

from __future__ import annotations

import math
import re

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from cinegen_app.kinematics.tree import Kinematics
from cinegen_app.model import Frame, Link, Robot
from cinegen_app.urdf.converting import node_names
from cinegen_app.urdf.export import robot_to_urdf
from cinegen_app.urdf.reading import parse_urdf
from cinegen_app.urdf.converting import robot_from_urdf

length = st.floats(-0.5, 0.5, allow_nan=False)
angle = st.one_of(st.floats(-math.pi, math.pi, allow_nan=False), st.sampled_from([0.0, math.pi / 2, math.pi]))


@st.composite
def robots(draw):
    robot = Robot(name="random")
    robot.base.name = draw(st.sampled_from([None, "root"]))
    for nid in range(1, draw(st.integers(1, 8)) + 1):
        pred = draw(st.integers(0, nid - 1))
        pars = dict(gamma=draw(angle), epsilon=draw(length), alpha=draw(angle), d=draw(length),
                    theta=draw(angle), r=draw(length))
        named = draw(st.booleans())
        kind = draw(st.sampled_from(["revolute", "prismatic", "fixed", "frame"]))
        if kind == "frame":
            robot.frames[nid] = Frame(id=nid, pred=pred, name=f"f{nid}" if named else None, **pars)
        else:
            lim = draw(st.sampled_from([None, (-1.0, 1.0)]))
            robot.links[nid] = Link(id=nid, pred=pred, joint=kind, limits=None if kind == "fixed" else lim,
                                    name=f"j{nid}" if draw(st.booleans()) else None,
                                    node_name=f"l{nid}" if named else None, **pars)
    return robot


@settings(max_examples=200, deadline=None)
@given(robots(), st.integers(0, 2**31))
def test_export_then_import_keeps_every_written_node_pose(robot, seed):
    text, _ = robot_to_urdf(robot)
    back = robot_from_urdf(parse_urdf(text, "random.urdf"))
    k1, k2 = Kinematics(robot), Kinematics(back)
    assert k2.n == k1.n
    names1 = node_names(robot)
    if robot.base.name is None:
        names1["base"] = 0
    rng = np.random.default_rng(seed)
    q1 = rng.uniform(-1, 1, k1.n)
    by_joint = {robot.links[j].joint_name: q1[c] for c, j in enumerate(k1.joints)}
    q2 = np.array([by_joint[back.links[j].joint_name] for j in k2.joints])
    P1, P2 = k1.forward(q1), k2.forward(q2)
    for name, nid in node_names(back).items():
        m = re.fullmatch(r"node(\d+)", name)
        orig = names1[name] if name in names1 else int(m.group(1))
        np.testing.assert_allclose(P2[nid], P1[orig], atol=1e-9, rtol=0, err_msg=name)
    assert set(names1) <= set(node_names(back))  # every named node is written
