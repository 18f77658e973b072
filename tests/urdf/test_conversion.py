"""URDF joints → Kleinfinger nodes: exact for every branch, checked against the URDF chain computed directly."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from cinegen_app import load_robot
from cinegen_app.kinematics.transforms import kk_transform
from cinegen_app.kinematics.tree import Kinematics
from cinegen_app.urdf.frames import joint_params, params_transform, transform_params

from .conftest import poses_by_name, write


def origin(xyz, rpy) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("xyz", rpy).as_matrix()  # URDF rpy: fixed axes x, y, z
    T[:3, 3] = xyz
    return T


def motion(kind, axis, q) -> np.ndarray:
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    M = np.eye(4)
    if kind == "prismatic":
        M[:3, 3] = q * a
    elif kind != "fixed":
        M[:3, :3] = Rotation.from_rotvec(q * a).as_matrix()
    return M


finite = st.floats(-2.0, 2.0, allow_nan=False)
angle = st.floats(-math.pi, math.pi, allow_nan=False)
tiny = st.sampled_from([0.0, 1e-16, 1e-13, 1e-9, 1e-6, 1e-4, 1e-3])


@st.composite
def transforms(draw):
    """Rigid transforms, many with z nearly (or exactly) parallel or antiparallel to the antecedent's."""
    xyz = [draw(finite) for _ in range(3)]
    if draw(st.booleans()):
        flip = draw(st.sampled_from([0.0, math.pi]))
        rpy = [draw(tiny) + flip, draw(tiny), draw(angle)]
    else:
        rpy = [draw(angle) for _ in range(3)]
    return origin(xyz, rpy)


@st.composite
def axes(draw):
    if draw(st.booleans()):
        return np.array([draw(tiny), draw(tiny), draw(st.sampled_from([1.0, -1.0]))])
    v = np.array([draw(finite) for _ in range(3)])
    return v if np.linalg.norm(v) > 1e-3 else np.array([1.0, 0.0, 0.0])


@settings(max_examples=300, deadline=None)
@given(transforms())
def test_any_rigid_transform_is_one_or_two_exact_nodes(T):
    params = transform_params(T)
    assert 1 <= len(params) <= 2
    np.testing.assert_allclose(params_transform(params), T, atol=1e-12, rtol=0)


@settings(max_examples=300, deadline=None)
@given(transforms(), axes(), st.sampled_from(["revolute", "prismatic"]), finite)
def test_joint_nodes_reproduce_origin_times_motion(T, axis, kind, q):
    pre, joint, after = joint_params(T, axis, kind == "prismatic")
    g, e, a, d, th, r = joint
    assert (th if kind == "revolute" else r) == 0.0  # the joint variable is the URDF joint value
    moved = kk_transform(g, e, a, d, th + q, r) if kind == "revolute" else kk_transform(g, e, a, d, th, r + q)
    got = params_transform(pre) @ moved @ after
    np.testing.assert_allclose(got, T @ motion(kind, axis, q), atol=1e-12, rtol=0)


CHAIN = [  # (name, type, xyz, rpy, axis or None for the default)
    ("rpy", "revolute", (0.1, -0.2, 0.3), (0.3, -0.7, 1.9), (0, 0, 1)),
    ("arbitrary", "revolute", (0.05, 0.02, 0.4), (0, 0, 0), (0.3, -0.5, 0.8)),
    ("antiparallel", "revolute", (0.2, 0.1, 0), (0, 0, 0), (0, 0, -1)),
    ("coaxial", "revolute", (0, 0, 0.2), (0, 0, 0.5), (0, 0, 1)),
    ("default_axis", "revolute", (0, 0, 0.25), (0, 0.2, 0), None),
    ("slide", "prismatic", (0.1, 0.3, -0.2), (1, 0.5, -0.25), (0.6, 0.8, 0)),
    ("near_parallel", "continuous", (0.03, 0, 0.1), (0, 0, 0), (0, 1e-7, 1)),
    ("fixed", "fixed", (0.01, 0.02, 0.03), (2.5, 0.4, -1.1), None),
    ("parallel_slide", "prismatic", (0.3, 0, 0.5), (0, 0, 0.7), (0, 0, 1)),
]


def chain_urdf(chain) -> str:
    links = ['<link name="l0"/>'] + [f'<link name="l{i + 1}"/>' for i in range(len(chain))]
    joints = []
    for i, (name, kind, xyz, rpy, axis) in enumerate(chain):
        ax = "" if axis is None else '<axis xyz="%s"/>' % " ".join(map(repr, axis))
        lim = '<limit lower="-2" upper="2" effort="1" velocity="1"/>' if kind in ("revolute", "prismatic") else ""
        joints.append(f'<joint name="{name}" type="{kind}"><parent link="l{i}"/><child link="l{i + 1}"/>'
                      f'<origin xyz="{" ".join(map(repr, xyz))}" rpy="{" ".join(map(repr, rpy))}"/>{ax}{lim}</joint>')
    return '<robot name="chain">' + "".join(links + joints) + "</robot>"


@pytest.mark.parametrize("k", range(len(CHAIN)))
def test_each_branch_alone_and_in_the_chain(tmp_path, k):
    for chain in ([CHAIN[k]], CHAIN[: k + 1]):
        robot = next(iter(load_robot(write(tmp_path, chain_urdf(chain))).robots.values()))
        kin = Kinematics(robot)
        rng = np.random.default_rng(k)
        for _ in range(10):
            qs = {name: rng.uniform(-2, 2) for name, *_ in chain}
            q = np.array([qs[robot.links[j].joint_name] for j in kin.joints])
            poses = poses_by_name(robot, kin, q)
            T = np.eye(4)
            for i, (name, kind, xyz, rpy, axis) in enumerate(chain):
                T = T @ origin(xyz, rpy) @ motion(kind, axis if axis is not None else (1, 0, 0), qs[name])
                np.testing.assert_allclose(poses[f"l{i + 1}"], T, atol=1e-12, rtol=0)


def test_limits_continuous_and_velocity(tmp_path):
    robot = next(iter(load_robot(write(tmp_path, chain_urdf(CHAIN))).robots.values()))
    by = {lk.joint_name: lk for lk in robot.links.values()}
    assert by["rpy"].limits == (-2.0, 2.0) and by["rpy"].velocity == 1.0
    assert by["near_parallel"].limits is None and by["near_parallel"].joint == "revolute"
    assert by["slide"].joint == "prismatic" and by["fixed"].joint == "fixed"
    assert all(lk.actuated == lk.movable for lk in robot.links.values())


def test_dh_style_urdf_needs_no_extra_frames(tmp_path):
    # modified-DH rows (alpha, a about/along the previous x, then theta about z): one node per joint
    rows = [(0.0, 0.0, 0.333), (-math.pi / 2, 0.0, 0.0), (math.pi / 2, 0.0, 0.316), (math.pi / 2, 0.0825, 0.0)]
    chain = [(f"j{i}", "revolute", (a, -math.sin(al) * dd, math.cos(al) * dd), (al, 0.0, 0.0), (0, 0, 1))
             for i, (al, a, dd) in enumerate(rows)]
    robot = next(iter(load_robot(write(tmp_path, chain_urdf(chain))).robots.values()))
    assert not robot.frames
    assert [lk.node_name for lk in robot.links.values()] == ["l1", "l2", "l3", "l4"]


def test_floating_root_joint_is_a_fixed_base_with_a_warning(tmp_path):
    text = ('<robot name="f"><link name="world"/><link name="base"/><link name="arm"/>'
            '<joint name="free" type="floating"><parent link="world"/><child link="base"/>'
            '<origin xyz="0 0 1" rpy="0 0 0.5"/></joint>'
            '<joint name="j" type="continuous"><parent link="base"/><child link="arm"/><axis xyz="0 1 0"/></joint>'
            '</robot>')
    doc = load_robot(write(tmp_path, text))
    assert any("floating joint 'free'" in w for w in doc.warnings)
    robot = doc.robots["f"]
    kin = Kinematics(robot)
    assert kin.n == 1
    np.testing.assert_allclose(poses_by_name(robot, kin, [0.0])["base"], origin((0, 0, 1), (0, 0, 0.5)), atol=1e-15)


def test_ids_are_depth_first_in_file_order_root_is_zero():
    import xml.etree.ElementTree as ET

    from .conftest import DATA

    path = DATA / "shapes.urdf"
    xml = ET.parse(path).getroot()
    joints = [j for j in xml if j.tag == "joint"]
    children = {}
    for j in joints:
        children.setdefault(j.find("parent").get("link"), []).append(j)
    order, stack = [], list(reversed(children["root"]))
    while stack:  # the documented rule, walked on the XML itself
        j = stack.pop()
        order.append(j.get("name"))
        stack.extend(reversed(children.get(j.find("child").get("link"), [])))
    robot = load_robot(path).robots["shapes"]
    by_id = sorted(robot.links.values(), key=lambda lk: lk.id)
    assert [lk.joint_name for lk in by_id] == order
    assert robot.base.name == "root"
    ids = sorted(list(robot.links) + list(robot.frames))
    assert ids == list(range(1, len(ids) + 1))
    kin = Kinematics(robot)
    assert [robot.links[j].joint_name for j in kin.joints] == [n for n in order if n != "j_fixed"]
