"""Constraint rows: loop closures, targets, locks (constraints.py vs the compiled kernels)."""

from __future__ import annotations

import math

import numpy as np
import pytest

import kinfixtures as fx
from cinegen_app.kinematics import Kinematics, LoopClosure, Target, TargetTask
from cinegen_app.kinematics import kernels as K
from cinegen_app.kinematics.kernels import layout as L
from cinegen_app.kinematics.kernels.layout import make_workspace
from cinegen_app.kinematics.constraints import as_target, pack_loops, pack_targets
from cinegen_app.kinematics.transforms import so3_exp
from cinegen_app.model import LoopConstraint


def fd_rows(obj, kin, q, h=1e-6):
    """Central finite differences of obj.residual."""
    cols = []
    for c in range(kin.n):
        dq = np.zeros(kin.n)
        dq[c] = h
        cols.append((obj.residual(kin, q + dq) - obj.residual(kin, q - dq)) / (2 * h))
    return np.array(cols).T


def kernel_rows(kin, q, targets):
    loops = pack_loops(kin)
    tg = pack_targets(kin, targets)
    ws = make_workspace(len(kin.nodes), kin.n, loops, tg)
    opts = np.zeros(L.N_OPTS)
    opts[L.O_CLAMP_M] = opts[L.O_CLAMP_RAD] = 1e9
    out = np.zeros(L.N_EVAL)
    K.evaluate(kin.arrays, loops, tg, opts, q, ws, True, True, out)
    return ws.J1, ws.v1, ws.J2, ws.v2, out


def closed_loop_kin(seed, kind):
    """A random tree plus a frame under one branch placed exactly on another branch's node at q:
    the loop between them is closed at q while both sides move with q."""
    robot = fx.random_tree(seed, 10)
    kin = Kinematics(robot)
    q = np.random.default_rng(seed).uniform(-1, 1, kin.n)
    poses = kin.forward(q)
    # two nodes on different branches if possible
    a = kin.nodes[-1]
    b = next((nid for nid in reversed(kin.nodes[1:-1]) if nid not in kin.path(a) and kin.path(nid)), kin.nodes[1])
    bld = fx._Builder()
    bld.poses = dict(poses)
    bld.next_id = max(kin.nodes) + 1
    c = bld.add_frame_pose(b, poses[a])
    robot.frames[c] = bld.frames[c]
    robot.loops = [LoopConstraint(a, c, kind)]
    kin = Kinematics(robot)
    return kin, q, LoopClosure(a, c, kind)


@pytest.mark.parametrize("kind", ["rigid", "revolute", "spherical"])
def test_loop_rows_are_the_derivative_of_the_residual(kind):
    """Truth: central finite differences of the loop residual at a closed configuration, on random
    trees whose loop joins two branches."""
    for seed in range(6):
        kin, q, lc = closed_loop_kin(seed, kind)
        assert np.abs(lc.residual(kin, q)).max() < 1e-9
        J = lc.jacobian(kin, q)
        assert J.shape == (lc.rows, kin.n)
        assert np.abs(J - fd_rows(lc, kin, q)).max() < 1e-7


def test_revolute_loop_rows_at_closure(fourbar_kin):
    """Truth: finite differences of the revolute-loop residual where the four-bar is closed."""
    kin = fourbar_kin
    q = kin.home()
    lp = kin.loops[0]
    lc = LoopClosure(lp.a, lp.b, lp.kind)
    assert np.abs(lc.residual(kin, q)).max() < 1e-9
    assert np.abs(lc.jacobian(kin, q) - fd_rows(lc, kin, q)).max() < 1e-7


def test_kernel_rows_equal_reference_objects():
    """Truth: the readable numpy constraint objects; same rows and residuals from the kernel,
    for every loop kind and every target dof combination."""
    robot, info = fx.delta()
    kin = Kinematics(robot)
    q = kin.home() + np.random.default_rng(1).uniform(-0.05, 0.05, kin.n)
    rng = np.random.default_rng(2)
    pose = np.eye(4)
    pose[:3, :3] = so3_exp(rng.normal(size=3))
    pose[:3, 3] = [0.05, 0.02, -0.3]
    for nt in range(4):
        for nr in range(4):
            targets = {info["platform"]: Target(pose, nt, nr)}
            J1, v1, J2, v2, _ = kernel_rows(kin, q, targets)
            ref_J1 = np.vstack([LoopClosure(lp.a, lp.b, lp.kind).jacobian(kin, q) for lp in kin.loops])
            ref_e1 = np.concatenate([LoopClosure(lp.a, lp.b, lp.kind).residual(kin, q) for lp in kin.loops])
            assert np.abs(J1 - ref_J1).max() < 1e-12 and np.abs(v1 + ref_e1).max() < 1e-12
            task = TargetTask(info["platform"], Target(pose, nt, nr))
            assert task.rows == nt + nr == J2.shape[0]
            if nt + nr:
                assert np.abs(J2 - task.jacobian(kin, q)).max() < 1e-12
                assert np.abs(v2 - task.residual(kin, q)).max() < 1e-12


def test_target_rows_are_minus_derivative_of_error():
    """Truth: finite differences: the target error (target - current) falls at rate J dq
    (rotation rows exact near the target)."""
    kin = Kinematics(fx.panda())
    q = fx.PANDA_READY + 0.1
    pose = kin.forward(q + 1e-3)[8]
    for nt, nr in ((3, 3), (3, 0), (0, 3), (2, 2), (1, 1)):
        task = TargetTask(8, Target(pose, nt, nr))
        assert np.abs(-task.jacobian(kin, q) - fd_rows(task, kin, q)).max() < 5e-3  # near target
        task0 = TargetTask(8, Target(kin.forward(q)[8], nt, nr))
        assert np.abs(-task0.jacobian(kin, q) - fd_rows(task0, kin, q)).max() < 1e-7


def test_target_validation():
    """Truth: the documented input contract: 4x4, (3,) or Target; NaN rejected with a clear
    message; infinite positions clipped; a sloppy rotation re-orthonormalised."""
    with pytest.raises(ValueError, match="NaN"):
        as_target(np.full(3, np.nan))
    bad = np.eye(4)
    bad[0, 3] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        as_target(bad)
    with pytest.raises(ValueError, match="shape"):
        as_target(np.zeros(5))
    with pytest.raises(ValueError, match="0-3"):
        as_target(Target(np.eye(4), 4, 0))
    t = as_target(np.array([np.inf, -np.inf, 1.0]))
    assert np.isfinite(t.pose).all() and t.pose[0, 3] > 1e5 and t.pose[1, 3] < -1e5
    assert (t.translation, t.rotation) == (3, 0)
    sloppy = np.eye(4)
    sloppy[:3, :3] *= 1.01
    R = as_target(sloppy).pose[:3, :3]
    assert np.allclose(R @ R.T, np.eye(3), atol=1e-12)
    assert math.isclose(np.linalg.det(R), 1.0)
