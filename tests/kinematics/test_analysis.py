"""Analysis: mobility, singular values, manipulability, nearest-singular direction."""

from __future__ import annotations

import numpy as np
import pytest

import kinfixtures as fx
from kinfixtures import library_robots
from cinegen_app.kinematics import Kinematics, Target, analyse, analyse_task, mobility
from cinegen_app.kinematics.analysis import constrained_basis, loop_jacobian
from test_tree import fd_jacobian


def test_mobility_of_known_mechanisms(fourbar_kin, delta_setup, stewart_setup, panda_kin):
    """Truth: textbook mobility: four-bar 1, Delta 3 (translations), Stewart 6, Panda 7; a locked
    crank leaves the four-bar rigid; library MiniDelta 3 and Stewart 6."""
    assert mobility(fourbar_kin) == 1
    assert mobility(fourbar_kin, locked={1: 1.0}) == 0
    assert mobility(delta_setup[0]) == 3
    assert mobility(stewart_setup[0]) == 6
    assert mobility(panda_kin) == 7
    lib = dict(library_robots())
    assert mobility(Kinematics(lib["minidelta.raff:minidelta"])) == 3
    assert mobility(Kinematics(lib["stewart.raff:stewart"])) == 6
    assert mobility(Kinematics(lib["fourbar.raff:fourbar"])) == 1


def test_constrained_motions_keep_loops_closed(delta_setup):
    """Truth: finite differences: moving along the constrained basis changes the loop residual only
    to second order, and the basis is orthonormal."""
    kin, _ = delta_setup
    q = kin.home()
    Bm = constrained_basis(kin, q)
    assert np.allclose(Bm.T @ Bm, np.eye(Bm.shape[1]), atol=1e-10)
    assert np.abs(loop_jacobian(kin, q) @ Bm).max() < 1e-10
    for k in range(Bm.shape[1]):
        assert kin.loop_error(q + 1e-4 * Bm[:, k]) < 1e-6


def test_singular_values_match_finite_difference_jacobian(panda_kin):
    """Truth: numpy's SVD of the central finite-difference Jacobian of forward()."""
    q = fx.PANDA_READY + 0.2
    a = analyse_task(panda_kin, q, 8)
    s = np.linalg.svd(fd_jacobian(panda_kin, q, 8), compute_uv=False)
    assert np.allclose(a.singular_values, s, atol=1e-7)
    assert a.manipulability == pytest.approx(np.prod(s), rel=1e-6)
    assert a.condition_number == pytest.approx(s[0] / s[-1], rel=1e-6)
    assert a.rank == 6
    pos = analyse_task(panda_kin, q, 8, q[:3] * 0 + panda_kin.forward(q)[8][:3, 3])
    assert np.allclose(pos.singular_values, np.linalg.svd(fd_jacobian(panda_kin, q, 8)[:3], compute_uv=False), atol=1e-7)


def test_puma_wrist_singularity_direction(puma_kin):
    """Truth: geometry: with q5 = 0 the axes of joints 4 and 6 line up, so turning 4 and 6 by
    equal and opposite amounts (or equal, if the axes point opposite ways) does not move the tool:
    the nearest-singular joint direction is that combination and its singular value is 0."""
    q = np.array([0.3, -0.6, -0.4, 0.5, 0.0, -0.2])
    a = analyse_task(puma_kin, q, 6)
    assert a.singular_values[-1] < 1e-12
    assert a.manipulability < 1e-12 and a.condition_number > 1e12
    d = a.singular_joint_direction
    assert np.linalg.norm(puma_kin.jacobian(q, 6) @ d) < 1e-12
    assert np.abs(d[[0, 1, 2, 4]]).max() < 1e-9
    assert abs(abs(d[3]) - abs(d[5])) < 1e-9 and abs(d[3]) == pytest.approx(2 ** -0.5)
    away = analyse_task(puma_kin, q + np.array([0, 0, 0, 0, 0.5, 0]), 6)
    assert away.singular_values[-1] > 1e-3


def test_delta_platform_task_has_three_dof(delta_setup):
    """Truth: a Delta platform only translates: projected on the loop-closing motions its 6-dof task
    has 3 non-zero singular values, the rotation directions are the singular ones."""
    kin, info = delta_setup
    q = kin.home()
    res = analyse(kin, q, {info["platform"]: kin.forward(q)[info["platform"]]})
    a = res[info["platform"]]
    assert a.rank == 3
    assert np.abs(a.singular_values[3:]).max() < 1e-9
    assert np.linalg.norm(a.singular_task_direction[:3]) < 1e-9  # hardest direction: a rotation
    only_pos = analyse_task(kin, q, info["platform"], Target(kin.forward(q)[info["platform"]], 3, 0))
    assert only_pos.rank == 3


def _closed(kin, rng, spread=0.15):
    """A random configuration near home with the loops closed (a solve with no target)."""
    from cinegen_app.kinematics import Solver
    return Solver(kin).solve(kin.clip(kin.home() + spread * rng.standard_normal(kin.n)), {}).q


@pytest.mark.parametrize("name", ["minidelta.raff:minidelta", "stewart.raff:stewart", "fourbar.raff:fourbar",
                                  "panda.raff:panda", "twoarm.raff:twoarm"])
def test_task_state_matches_the_numpy_projection(name):
    """Truth: numpy: J B B^T with B from constrained_basis (LAPACK's SVD of the loop rows), the SVD
    of that product and forward(); at random closed configurations, with and without a locked
    joint (the four-bar's redundant planar loop rows exercise the rank decision)."""
    from cinegen_app.kinematics.analysis import task_state
    robot = dict(library_robots())[name]
    kin = Kinematics(robot)
    node = robot.sensor_constraints[0].node
    rng = np.random.default_rng(len(name))
    for trial in range(8):
        q = _closed(kin, rng)
        locked = {kin.joints[trial % kin.n]: 0.0} if trial % 2 else None
        for rows in (3, 6):
            B = constrained_basis(kin, q, locked)
            ref = np.asarray(kin.jacobian(q, node))[:rows] @ B @ B.T
            st = task_state(kin, q, node, rows, locked)
            np.testing.assert_allclose(st.jacobian, ref, atol=1e-12)
            np.testing.assert_allclose(st.singular_values, np.linalg.svd(ref, compute_uv=False), atol=1e-12)
            np.testing.assert_allclose(st.pose, kin.forward(q)[node], atol=1e-15)


def test_task_state_motions_keep_the_loops_closed(delta_setup):
    """Truth: finite differences: a joint motion dq = pinv(J B B^T) dx moves the tip by dx to first
    order while the loop residual stays second order."""
    from cinegen_app.kinematics.analysis import task_state
    kin, _ = delta_setup
    q = kin.home()
    tip = kin.nodes[-1]
    st = task_state(kin, q, tip, 3)
    dx = np.array([1e-5, -2e-5, 1.5e-5])
    dq = np.linalg.pinv(st.jacobian) @ dx
    assert kin.loop_error(q + dq) < 1e-8
    moved = kin.forward(q + dq)[tip][:3, 3] - st.pose[:3, 3]
    np.testing.assert_allclose(moved, dx, atol=1e-8)


def test_task_state_refuses_bad_input(panda_kin):
    from cinegen_app.kinematics.analysis import task_state
    with pytest.raises(ValueError, match="unknown node"):
        task_state(panda_kin, panda_kin.home(), 999, 3)
    with pytest.raises(ValueError, match="rows"):
        task_state(panda_kin, panda_kin.home(), panda_kin.nodes[-1], 7)
    with pytest.raises(ValueError):
        task_state(panda_kin, np.full(panda_kin.n, np.nan), panda_kin.nodes[-1], 3)
