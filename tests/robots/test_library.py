"""The robot library (robots/*.raff): every file loads with cinegen's parser, cites its
source, keeps its home inside its limits, declares a gizmo sensor and drag handles; the
serial arms reproduce their published tables (checked with an independent Kleinfinger
product and with the publishers' own conventions: Craig's modified-DH matrix, the
standard-DH product, closed-form positions)."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

import cinegen_app
import truth

ROOT = Path(__file__).resolve().parents[2]
ROBOTS = ROOT / "robots"

DEG = np.pi / 180

# file -> words its header comment must contain (the cited source)
LIBRARY = {
    "minidelta.raff": ["Trossen", "457.3", "115", "112", "232"],
    "panda.raff": ["Franka", "0.333", "0.316", "0.0825", "0.384", "0.088", "0.107"],
    "fourbar.raff": ["Grashof", "Norton"],
    "puma560.raff": ["Craig", "431.8", "20.32", "149.09", "433.07"],
    "rv-m1.raff": ["Mitsubishi", "RV-M1", "250", "220", "160", "72"],
    "rv-m1-spaceball.raff": ["Mitsubishi", "RV-M1", "250", "220", "160", "72"],
    "stanford.raff": ["AIM-177", "412", "154", "263"],
    "stewart.raff": ["JPE", "R_B = 200", "R_P = 120", "alpha_B = 20", "alpha_P = 100"],
    "twoarm.raff": ["Siciliano", "2.9.7", "a2 = 250", "d4 = 250", "d6 = 80"],
}


def header_comment(text: str) -> str:
    return text.split("\nRAFF", 1)[0]


def load(name):
    doc = cinegen_app.load_raff(ROBOTS / name)
    assert len(doc.robots) == 1
    return doc, next(iter(doc.robots.values()))


@pytest.mark.parametrize("name", sorted(LIBRARY))
def test_file_loads_cites_source_and_is_consistent(name):
    """Truth: the library's rules: a loadable file whose leading comment names its
    source; home (theta or r) within limits; a gizmo sensor; sensor constraints only on
    existing nodes and only naming declared sensors; every graphics file exists."""
    text = (ROBOTS / name).read_text()
    head = header_comment(text)
    assert head.strip().startswith("//"), "the file must start with a comment"
    assert re.search(r"source|table|dimensions", head, re.I)
    for word in LIBRARY[name]:
        assert word in head, f"{name}: header should cite {word!r}"
    doc, robot = load(name)
    assert not doc.warnings, doc.warnings
    assert any(s.device == "gizmo" for s in doc.sensors.values())
    assert robot.sensor_constraints, "the end-effector(s) need drag handles"
    nodes = {0, *robot.links, *robot.frames}
    for sc in robot.sensor_constraints:
        assert sc.node in nodes
        assert all(s == 0 or s in doc.sensors for s in sc.sensors)
    for link in robot.links.values():
        if link.limits is None or link.joint == "fixed":
            continue
        lo, hi = link.limits
        v = link.theta if link.joint == "revolute" else link.r
        assert lo <= v <= hi, f"{name}: link {link.id} home {v} outside {link.limits}"
    for n in [robot.base, *robot.links.values(), *robot.frames.values()]:
        for f in n.filenames:
            assert Path(f).is_file(), f
    # the loops close at home (independent Kleinfinger product), open trees trivially
    err = truth.all_loop_errors(robot)
    assert err.size == 0 or np.abs(err).max() < 1e-9


# ---------------------------------------------------------------- Panda
FRANKA_MDH = [  # a (m), d (m), alpha (rad): Franka's published table
    (0.0, 0.333, 0.0), (0.0, 0.0, -np.pi / 2), (0.0, 0.316, np.pi / 2), (0.0825, 0.0, np.pi / 2),
    (-0.0825, 0.384, -np.pi / 2), (0.0, 0.0, np.pi / 2), (0.088, 0.0, np.pi / 2),
]
FRANKA_FLANGE_D = 0.107
FRANKA_QMIN = [-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973]
FRANKA_QMAX = [2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973]


def franka_fk(q):
    t = np.eye(4)
    for (a, d, al), th in zip(FRANKA_MDH, q):
        t = t @ truth.craig_mdh(a, al, d, th)
    return t @ truth.craig_mdh(0, 0, FRANKA_FLANGE_D, 0)


def test_panda_matches_franka_table():
    """Truth: Franka's DH table. At q = 0 the flange is at (0.088, 0, 0.926) m with its z
    axis down (closed form: x = a4 + a5 + a7, z = d1 + d3 + d5 - d_flange); at the ready
    pose and at random poses the file agrees with Craig's matrix product of the table;
    the limits are Franka's; home is the ready pose; 7 revolute joints (redundant)."""
    _, robot = load("panda.raff")
    joints = truth.joint_ids(robot)
    assert joints == list(range(1, 8))
    assert all(robot.links[j].joint == "revolute" for j in joints)
    zero = {j: 0.0 for j in joints}
    flange = truth.fk(robot, zero)[8]
    np.testing.assert_allclose(flange[:3, 3], [0.0825 - 0.0825 + 0.088, 0, 0.333 + 0.316 + 0.384 - 0.107],
                               atol=1e-12)
    np.testing.assert_allclose(flange[:3, :3], np.diag([1.0, -1.0, -1.0]), atol=1e-12)
    ready = np.array([0, -np.pi / 4, 0, -3 * np.pi / 4, 0, np.pi / 2, np.pi / 4])
    np.testing.assert_allclose([robot.links[j].theta for j in joints], ready, atol=1e-12)
    rng = np.random.default_rng(1)
    for q in [ready, *rng.uniform(-2.5, 2.5, (5, 7))]:
        np.testing.assert_allclose(truth.fk(robot, dict(zip(joints, q)))[8], franka_fk(q), atol=1e-12)
    for j, lo, hi in zip(joints, FRANKA_QMIN, FRANKA_QMAX):
        np.testing.assert_allclose(robot.links[j].limits, (lo, hi), atol=1e-5)
    # hand TCP: 0.1034 m along the flange z, rotated -45 deg
    hand = np.linalg.inv(truth.fk(robot)[8]) @ truth.fk(robot)[9]
    np.testing.assert_allclose(hand[:3, 3], [0, 0, 0.1034], atol=1e-12)
    np.testing.assert_allclose(hand[:2, 0], [np.cos(-np.pi / 4), np.sin(-np.pi / 4)], atol=1e-12)
    assert any(sc.node == 8 for sc in robot.sensor_constraints)


def std_dh(theta, d, a, alpha):
    """The standard (distal) DH link matrix Rz(theta) Tz(d) Tx(a) Rx(alpha), written out."""
    ct, st, ca, sa = np.cos(theta), np.sin(theta), np.cos(alpha), np.sin(alpha)
    return np.array([
        [ct, -st * ca, st * sa, a * ct],
        [st, ct * ca, -ct * sa, a * st],
        [0, sa, ca, d],
        [0, 0, 0, 1.0],
    ])


# ---------------------------------------------------------------- PUMA 560
A2, A3, D3, D4 = 0.4318, 0.02032, 0.14909, 0.43307  # Craig sec. 3.7


def test_puma560_matches_craig_closed_form():
    """Truth: Craig's closed-form wrist-centre position (eq. 3.14) and his modified-DH
    matrix product for the PUMA 560 table; the limit widths are Unimation's."""
    _, robot = load("puma560.raff")
    joints = truth.joint_ids(robot)
    assert joints == list(range(1, 7))
    table = [(0, 0, 0), (0, 0, -np.pi / 2), (A2, D3, 0), (A3, D4, -np.pi / 2),
             (0, 0, np.pi / 2), (0, 0, -np.pi / 2)]  # (a_{i-1}, d_i, alpha_{i-1})
    rng = np.random.default_rng(2)
    for q in [np.zeros(6), np.array([robot.links[j].theta for j in joints]), *rng.uniform(-3, 3, (5, 6))]:
        poses = truth.fk(robot, dict(zip(joints, q)))
        c1, s1 = np.cos(q[0]), np.sin(q[0])
        c2, s2 = np.cos(q[1]), np.sin(q[1])
        c23, s23 = np.cos(q[1] + q[2]), np.sin(q[1] + q[2])
        reach = A2 * c2 + A3 * c23 - D4 * s23
        wrist = [c1 * reach - D3 * s1, s1 * reach + D3 * c1, -A3 * s23 - A2 * s2 - D4 * c23]
        for node in (4, 5, 6):
            np.testing.assert_allclose(poses[node][:3, 3], wrist, atol=1e-12)
        t = np.eye(4)
        for (a, d, al), th in zip(table, q):
            t = t @ truth.craig_mdh(a, al, d, th)
        np.testing.assert_allclose(poses[6], t, atol=1e-12)
    widths = [np.ptp(robot.links[j].limits) / DEG for j in joints]
    np.testing.assert_allclose(widths, [320, 270, 270, 280, 200, 532], atol=1e-9)


# ---------------------------------------------------------------- Stanford arm
STANFORD_DH = [  # (theta offset, d, a, alpha) of Corke's mdl_stanford (AIM-177)
    (0, 0.412, 0, -np.pi / 2), (0, 0.154, 0, np.pi / 2), (-np.pi / 2, 0, 0, 0),
    (0, 0, 0, -np.pi / 2), (0, 0, 0, np.pi / 2), (0, 0.263, 0, 0),
]


def test_stanford_matches_standard_dh_table():
    """Truth: the standard-DH product of the Stanford arm's table (joint 3 prismatic,
    stroke 12..50 in); the boom axis is z of link 3 and moves the wrist linearly."""
    _, robot = load("stanford.raff")
    joints = truth.joint_ids(robot)
    assert [robot.links[j].joint for j in joints] == ["revolute"] * 2 + ["prismatic"] + ["revolute"] * 3
    np.testing.assert_allclose(robot.links[3].limits, (12 * 0.0254, 50 * 0.0254), atol=1e-12)
    rng = np.random.default_rng(3)
    for _ in range(6):
        q = rng.uniform(-2.5, 2.5, 6)
        q[2] = rng.uniform(0.31, 1.27)
        t = np.eye(4)
        for k, (off, d, a, al) in enumerate(STANFORD_DH):
            if k == 2:
                t = t @ std_dh(off, q[2], a, al)
            else:
                t = t @ std_dh(q[k] + off, d, a, al)
        np.testing.assert_allclose(truth.fk(robot, dict(zip(joints, q)))[7], t, atol=1e-12)
    p1 = truth.fk(robot, {3: 0.5})[4][:3, 3]
    p2 = truth.fk(robot, {3: 0.8})[4][:3, 3]
    np.testing.assert_allclose(np.linalg.norm(p2 - p1), 0.3, atol=1e-12)


# ---------------------------------------------------------------- RV-M1
def test_rv_m1_matches_arm_plane_closed_form_and_manual_ranges():
    """Truth: the RV-M1's planar arm closed form (waist azimuth, then 250 / 220 / 160 / 72 mm
    links at absolute angles q2, q2+q3, q2+q3+q4) and the manual's range widths
    (300, 130, 110, 180, 360 deg); the roll axis is the hand axis."""
    _, robot = load("rv-m1.raff")
    joints = truth.joint_ids(robot)
    assert joints == [1, 2, 3, 4, 5]
    widths = [np.ptp(robot.links[j].limits) / DEG for j in joints]
    np.testing.assert_allclose(widths, [300, 130, 110, 180, 360], atol=1e-9)
    rng = np.random.default_rng(4)
    for q in rng.uniform(-2, 2, (6, 5)):
        poses = truth.fk(robot, dict(zip(joints, q)))
        s, e, w = q[1], q[1] + q[2], q[1] + q[2] + q[3]
        rad = 0.220 * np.cos(s) + 0.160 * np.cos(e) + 0.072 * np.cos(w)
        h = 0.250 + 0.220 * np.sin(s) + 0.160 * np.sin(e) + 0.072 * np.sin(w)
        np.testing.assert_allclose(poses[6][:3, 3], [rad * np.cos(q[0]), rad * np.sin(q[0]), h], atol=1e-12)
        hand_axis = (poses[6][:3, 3] - poses[4][:3, 3]) / 0.072
        np.testing.assert_allclose(poses[5][:3, 2], hand_axis, atol=1e-12)


# ---------------------------------------------------------------- two arms
SICILIANO = [(0, 0, np.pi / 2), (0.25, 0, 0), (0, 0, np.pi / 2), (0, 0.25, -np.pi / 2),
             (0, 0, np.pi / 2), (0, 0.08, 0)]  # (a, d, alpha), sec. 2.9.7


def test_twoarm_is_two_siciliano_arms_on_one_torso():
    """Truth: each arm reproduces the standard-DH product of the anthropomorphic arm with
    spherical wrist (a2 = d4 = 0.25, d6 = 0.08 m) from its shoulder, the shoulders sit
    0.4 m high and 0.2 m either side, and both hands have drag handles."""
    _, robot = load("twoarm.raff")
    assert robot.links[1].joint == "fixed"
    rng = np.random.default_rng(5)
    for first, hand, side in ((11, 17, -1), (21, 27, 1)):
        ids = list(range(first, first + 6))
        for q in [np.array([robot.links[j].theta for j in ids]), *rng.uniform(-2, 2, (4, 6))]:
            poses = truth.fk(robot, dict(zip(ids, q)))
            shoulder = poses[first]
            np.testing.assert_allclose(shoulder[:3, 3], [0, 0.2 * side, 0.4], atol=1e-12)
            mount = shoulder @ np.linalg.inv(truth.rz(q[0]))  # the arm's frame 0
            t = mount.copy()
            for (a, d, al), th in zip(SICILIANO, q):
                t = t @ std_dh(th, d, a, al)
            np.testing.assert_allclose(poses[hand], t, atol=1e-12)
    home = truth.fk(robot)
    # mirror-symmetric home: the hands mirror each other in the x-z plane
    np.testing.assert_allclose(home[17][:3, 3] * [1, -1, 1], home[27][:3, 3], atol=1e-12)
    assert {sc.node for sc in robot.sensor_constraints} == {17, 27}
