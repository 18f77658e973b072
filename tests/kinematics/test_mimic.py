"""Mimic joints (joint = multiplier * master + offset) in forward kinematics, Jacobians and the solver."""

from __future__ import annotations

import math

import numpy as np
import pytest

from kinfixtures import gripper

from cinegen_app.kinematics import Kinematics, KinematicsError, Solver
from cinegen_app.model import Link, Mimic


def closed_form(theta, qa, qb):
    """Truth: finger origins by hand: Rz(theta) applied to (0, -qa, 0.1) and (0, qb, 0.1)."""
    c, s = math.cos(theta), math.sin(theta)
    return np.array([qa * s, -qa * c, 0.1]), np.array([-qb * s, qb * c, 0.1])


@pytest.mark.parametrize("mul,off", [(1.0, 0.0), (-0.5, 0.01), (2.0, -0.002)])
def test_forward_follows_the_master(mul, off):
    """Truth: the closed-form finger positions, with qb = mul * qa + off whatever q[b] holds."""
    kin = Kinematics(gripper(mul, off, b_limits=(-1.0, 1.0)))
    rng = np.random.default_rng(0)
    for _ in range(10):
        q = rng.uniform(-0.5, 0.5, kin.n)
        q[kin.joint_index[3]] = 123.0  # ignored: the mimic follows its master
        poses = kin.forward(q)
        pa, pb = closed_form(q[0], q[1], mul * q[1] + off)
        assert np.allclose(poses[2][:3, 3], pa, atol=1e-12)
        assert np.allclose(poses[3][:3, 3], pb, atol=1e-12)
        ref = kin.forward_reference(q)
        assert np.allclose(ref[3], poses[3], atol=1e-12)


def test_jacobian_folds_the_mimic_column_into_the_master():
    """Truth: central finite differences of the kernel forward kinematics; the mimic's own column is
    zero (moving q[b] alone moves nothing)."""
    kin = Kinematics(gripper(-0.7, 0.003, b_limits=(-1.0, 1.0)))
    q = np.array([0.4, 0.02, 0.0])
    h = 1e-7
    for node in (2, 3, 4):
        J = kin.jacobian(q, node)
        assert np.allclose(J, kin.jacobian_reference(q, node), atol=1e-12)
        for c in range(kin.n):
            dq = np.zeros(kin.n)
            dq[c] = h
            fd = (kin.forward(q + dq)[node][:3, 3] - kin.forward(q - dq)[node][:3, 3]) / (2 * h)
            assert np.allclose(J[:3, c], fd, atol=1e-7)
    assert np.all(kin.jacobian(q, 3)[:, kin.joint_index[3]] == 0.0)


def test_solver_moves_the_master_and_keeps_the_mimic_on_it():
    """Truth: the closed form: driving finger b to a reachable point moves finger a so that
    qb = 2 qa + 0.001, and the returned q holds that relation."""
    kin = Kinematics(gripper(2.0, 0.001, b_limits=(-1.0, 1.0)))
    solver = Solver(kin)
    q0 = kin.clip(np.array([0.2, 0.01, 0.0]))
    _, goal = closed_form(0.2, 0.0, 0.031)  # qb = 0.031 -> qa = 0.015
    res = solver.solve(q0, {3: goal}, locked={1: 0.2})
    assert res.converged
    assert res.q[1] == pytest.approx(0.015, abs=1e-7)
    assert res.q[kin.joint_index[3]] == pytest.approx(2.0 * res.q[1] + 0.001, abs=1e-12)
    step = solver.step(q0, {2: closed_form(0.2, 0.012, 0.0)[0]})
    assert step.q[kin.joint_index[3]] == pytest.approx(2.0 * step.q[1] + 0.001, abs=1e-12)


def test_mimic_limits_hold_through_the_master():
    """Truth: finger b's limit 0.03 with multiplier 1 caps finger a at 0.03 (its own is 0.04): a
    target beyond it leaves both at 0.03, never more."""
    kin = Kinematics(gripper())
    assert kin.limits[1].tolist() == [0.0, 0.03]
    solver = Solver(kin)
    q = kin.clip(np.zeros(kin.n))
    far = closed_form(0.0, 0.05, 0.0)[0]
    for _ in range(60):
        res = solver.step(q, {2: far}, locked={1: 0.0})
        q = res.q
        assert q[1] <= 0.03 + 1e-15 and q[2] <= 0.03 + 1e-15
    assert q[1] == pytest.approx(0.03)
    assert res.status == "limited"


def test_bad_mimics_are_named():
    """Truth: the error contract: an unknown master, a mimic loop, a locked mimic joint."""
    robot = gripper()
    robot.links[3].mimic = Mimic(9)
    with pytest.raises(KinematicsError, match="joint 3 mimics 9"):
        Kinematics(robot)
    robot = gripper()
    robot.links[2].mimic = Mimic(3)
    with pytest.raises(KinematicsError, match="in a loop"):
        Kinematics(robot)
    kin = Kinematics(gripper())
    with pytest.raises(ValueError, match="cannot lock joint 3: it follows joint 2"):
        Solver(kin).step(kin.clip(np.zeros(3)), {}, locked={3: 0.01})


def test_mimic_chains_compose():
    """Truth: composition by hand: c = 3 b + 1 and b = -2 a + 0.5 give c = -6 a + 2.5."""
    robot = gripper(-2.0, 0.5, b_limits=(-10.0, 10.0))
    robot.links[5] = Link(id=5, pred=1, joint="prismatic", mimic=Mimic(3, 3.0, 1.0))
    kin = Kinematics(robot)
    assert kin.mimic[5] == (2, -6.0, 2.5)
    q = np.array([0.0, 0.1, 0.0, 0.0])
    assert kin.forward(q)[5][2, 3] == pytest.approx(0.1 + (-6.0 * 0.1 + 2.5))


def test_mobility_counts_a_mimic_with_its_master():
    """Truth: counting by hand: wrist + finger a (finger b follows) = 2 degrees of freedom."""
    from cinegen_app.kinematics import mobility
    kin = Kinematics(gripper())
    assert kin.n == 3
    assert mobility(kin, kin.clip(np.zeros(3))) == 2
