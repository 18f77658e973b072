"""Target priority levels: pins (level 0) hold, the dragged target (level 1) gets what is left.

Truths: forward kinematics of the hand before / after (closed-form check of the pin), a
constrained optimisation by scipy (SLSQP: the elbow as close to its goal as the pinned hand
allows) for "as far as the null space allows", the recursive task-priority formula written with
numpy.linalg.pinv for the kernel, and loop closure errors for the MiniDelta.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import minimize

from cinegen_app.kinematics import Kinematics, Solver
from cinegen_app.kinematics import kernels as K
from cinegen_app.kinematics.constraints import Target, as_target, pack_targets
from cinegen_app.kinematics.transforms import so3_exp
from kinfixtures import library_robots

ELBOW = 4  # the Panda's link 4: its frame sits on the elbow joint (joint 4's axis)
TICKS = 400  # real-time steps of a drag (0.8 s at 500 Hz)


@pytest.fixture(scope="module")
def lib():
    return {key.split(":")[1]: Kinematics(robot) for key, robot in library_robots()}


def drag(kin, targets, ticks=TICKS, q=None):
    solver = Solver(kin)
    q = kin.home() if q is None else q
    res = None
    for _ in range(ticks):
        res = solver.step(q, targets)
        q = res.q
    return q, res


def panda_drag(kin, offset, priority):
    """Hand held (full pose), elbow pulled by `offset` (position goal, `priority` or plain)."""
    q0 = kin.home()
    T0 = kin.forward(q0)
    hand = kin.nodes[-1]
    goal = T0[ELBOW][:3, 3] + offset
    elbow = goal if priority is None else Target(goal, 3, 0, priority=priority)
    q, res = drag(kin, {hand: T0[hand].copy(), ELBOW: elbow})
    T1 = kin.forward(q)
    hand_drift = np.linalg.norm(T1[hand][:3, 3] - T0[hand][:3, 3])
    hand_turn = np.linalg.norm(T1[hand][:3, :3] - T0[hand][:3, :3])
    elbow_moved = np.linalg.norm(T1[ELBOW][:3, 3] - T0[ELBOW][:3, 3])
    return q, res, hand_drift, hand_turn, elbow_moved, np.linalg.norm(T1[ELBOW][:3, 3] - goal)


def best_elbow_distance(kin, goal, q0):
    """Truth: SLSQP, min |elbow - goal|^2 subject to the hand's pose at home, within the limits."""
    T0 = kin.forward(q0)
    hand = kin.nodes[-1]
    lim = kin.arrays

    def hand_err(q):
        T = kin.forward(q)[hand]
        return np.concatenate([T[:3, 3] - T0[hand][:3, 3], (T[:3, :3] - T0[hand][:3, :3]).ravel()])

    out = minimize(lambda q: float(np.sum((kin.forward(q)[ELBOW][:3, 3] - goal) ** 2)), q0,
                   method="SLSQP", bounds=list(zip(lim.lo, lim.hi)),
                   constraints=[{"type": "eq", "fun": hand_err}], options={"maxiter": 300, "ftol": 1e-14})
    assert np.abs(hand_err(out.x)).max() < 1e-7
    return float(np.sqrt(out.fun))


def test_pinned_hand_holds_while_the_elbow_is_pulled_along_x(lib):
    """Pulled 50 mm along x (the pinned hand leaves it no first-order motion there): the hand
    stays within 1 mm (FK before / after), the elbow gets as close as SLSQP's constrained
    optimum allows."""
    kin = lib["panda"]
    offset = np.array([0.05, 0.0, 0.0])
    _, res, drift, turn, _, dist = panda_drag(kin, offset, priority=1)
    assert drift < 1e-3 and turn < 1e-3
    best = best_elbow_distance(kin, kin.forward(kin.home())[ELBOW][:3, 3] + offset, kin.home())
    assert dist <= best + 1e-3
    assert res.loop_error == 0.0


def test_pinned_hand_holds_while_the_elbow_swings_sideways(lib):
    """Pulled 50 mm sideways (y): the elbow swings at least 30 mm (the self-motion allows it), the
    hand stays within 1 mm; the elbow ends within 1 mm of SLSQP's constrained optimum."""
    kin = lib["panda"]
    offset = np.array([0.0, 0.05, 0.0])
    _, _, drift, turn, moved, dist = panda_drag(kin, offset, priority=1)
    assert drift < 1e-3 and turn < 1e-3
    assert moved >= 0.03
    best = best_elbow_distance(kin, kin.forward(kin.home())[ELBOW][:3, 3] + offset, kin.home())
    assert dist <= best + 1e-3


def test_same_priority_is_the_old_compromise(lib):
    """Without priorities (or with every target on one level, whatever its number) both targets
    share one level: the same steps bit for bit, and the hand drifts (the compromise the levels
    remove: > 10 mm here, not within 1 mm)."""
    kin = lib["panda"]
    offset = np.array([0.05, 0.0, 0.0])
    q_plain, _, drift, *_ = panda_drag(kin, offset, priority=None)
    assert drift > 0.01
    T0 = kin.forward(kin.home())
    hand = kin.nodes[-1]
    goal = T0[ELBOW][:3, 3] + offset
    for p in (0, 3):
        q_same, _ = drag(kin, {hand: Target(T0[hand].copy(), 3, 3, priority=p),
                               ELBOW: Target(goal, 3, 0, priority=p)})
        assert np.array_equal(q_same, q_plain)


def test_only_the_order_of_priorities_matters(lib):
    """Levels 0 / 1 and 2 / 7 are the same two levels (bit for bit); swapping them swaps which
    target holds (the elbow pinned, the hand pulled: the elbow stays within 1 mm)."""
    kin = lib["panda"]
    T0 = kin.forward(kin.home())
    hand = kin.nodes[-1]
    goal = T0[ELBOW][:3, 3] + [0.05, 0.0, 0.0]
    qa, _ = drag(kin, {hand: Target(T0[hand].copy(), 3, 3, 0), ELBOW: Target(goal, 3, 0, 1)}, ticks=50)
    qb, _ = drag(kin, {hand: Target(T0[hand].copy(), 3, 3, 2), ELBOW: Target(goal, 3, 0, 7)}, ticks=50)
    assert np.array_equal(qa, qb)
    far = T0[hand].copy()
    far[:3, 3] += [0.0, 0.0, 0.08]
    q, _ = drag(kin, {hand: Target(far, 3, 0, 1), ELBOW: Target(T0[ELBOW][:3, 3].copy(), 3, 0, 0)})
    T1 = kin.forward(q)
    assert np.linalg.norm(T1[ELBOW][:3, 3] - T0[ELBOW][:3, 3]) < 1e-3
    assert np.linalg.norm(T1[hand][:3, 3] - T0[hand][:3, 3]) > 0.02  # the hand did move up


def test_a_pin_never_opens_a_loop(lib):
    """MiniDelta: the platform pinned at a tilted pose it cannot take (a Delta platform stays
    level: the pin conflicts with the loops), a motor link pulled: every step keeps the loops
    closed; the pinned position holds within 1 mm while the motor link is pulled."""
    kin = lib["minidelta"]
    solver = Solver(kin)
    q = kin.home()
    T0 = kin.forward(q)
    tilted = T0[30].copy()
    tilted[:3, :3] = so3_exp(np.array([0.2, 0.0, 0.0])) @ tilted[:3, :3]
    motor_goal = T0[1][:3, 3] + [0.0, 0.0, -0.03]
    targets = {30: Target(tilted, 3, 3, priority=0), 1: Target(motor_goal, 3, 0, priority=1)}
    for _ in range(200):
        res = solver.step(q, targets)
        q = res.q
        assert res.loop_error <= 1e-9
    T1 = kin.forward(q)
    assert np.linalg.norm(T1[30][:3, 3] - T0[30][:3, 3]) < 1e-3
    assert np.allclose(T1[30][:3, :3], np.eye(3), atol=1e-9)  # still level: the loops won


def test_pins_and_locks_on_the_delta(lib):
    """MiniDelta with the platform's position pinned: a pulled motor link cannot move (the
    platform position fixes the motors), so the motor angles stay put (within 1e-6 rad)."""
    kin = lib["minidelta"]
    q0 = kin.home()
    T0 = kin.forward(q0)
    targets = {30: Target(T0[30][:3, 3].copy(), 3, 0, priority=0),
               1: Target(T0[1][:3, 3] + [0.0, 0.0, -0.03], 3, 0, priority=1)}
    q, res = drag(kin, targets, ticks=100)
    motors = [kin.joint_index[m] for m in (1, 11, 21)]
    assert np.allclose(q[motors], q0[motors], atol=1e-6)
    assert res.loop_error <= 1e-9


def pinv_levels(J1, v1, blocks, z):
    """Truth: recursive task priority with numpy pinv (Siciliano & Slotine), blocks [(J, v)]."""
    n = blocks[0][0].shape[1]
    P = np.eye(n)
    dq = np.zeros(n)
    if J1.size:
        dq = np.linalg.pinv(J1, rcond=1e-12) @ v1
        P = np.eye(n) - np.linalg.pinv(J1, rcond=1e-12) @ J1
    for J, v in blocks:
        A = J @ P
        PA = np.linalg.pinv(A, rcond=1e-10)
        dq = dq + PA @ (v - J @ dq)
        P = P - PA @ A
    return dq, P @ z


@pytest.mark.parametrize("seed", range(8))
def test_priority_solve_levels_equals_the_pinv_recursion(seed):
    """The compiled level chain against numpy's pinv recursion (undamped), rows of the levels
    interleaved (the kernel reads each row's level)."""
    rng = np.random.default_rng(seed)
    n = 9
    J1 = rng.normal(size=(2, n))
    v1 = J1 @ rng.normal(size=n)
    sizes = (3, 2, 2)
    blocks = [(rng.normal(size=(m, n)), rng.normal(size=m)) for m in sizes]
    z = rng.normal(size=n)
    order = rng.permutation(sum(sizes))
    lev = np.repeat(np.arange(len(sizes)), sizes)[order]
    J2 = np.vstack([b[0] for b in blocks])[order]
    v2 = np.concatenate([b[1] for b in blocks])[order]
    dq, dqn, sv = np.zeros(n), np.zeros(n), np.zeros(sum(sizes))
    nsv = K.priority_solve_levels(J1, v1, np.ascontiguousarray(J2), v2.copy(), lev.astype(np.int64), 3,
                                  np.ones(n), z, 1e-10, 1e-9, 0.0, 0.0, dq, dqn, sv)
    ref_dq, ref_dqn = pinv_levels(J1, v1, blocks, z)
    assert np.allclose(dq, ref_dq, atol=1e-8)
    assert np.allclose(dqn, ref_dqn, atol=1e-8)
    assert nsv == sum(sizes) and np.all(np.diff(sv[:nsv]) <= 0)


def test_priority_validation_and_packing(lib):
    """A priority must be an integer >= 0 (the error names the node); packed levels keep the
    order without gaps."""
    kin = lib["panda"]
    T = kin.forward(kin.home())
    solver = Solver(kin)
    with pytest.raises(ValueError, match="priority of node 4"):
        solver.step(kin.home(), {4: Target(T[4], 3, 3, priority=-1)})
    with pytest.raises(ValueError, match="priority of node 4"):
        solver.step(kin.home(), {4: Target(T[4], 3, 3, priority=0.5)})
    with pytest.raises(ValueError, match="integer"):
        as_target(Target(T[4], 3, 3, priority="high"))
    tg = pack_targets(kin, {4: Target(T[4], 3, 0, 5), 9: T[9], 6: Target(T[6], 3, 3, 2)})
    assert tg.level.tolist() == [2, 0, 1]


def test_solve_honours_the_levels(lib):
    """`solve` uses the same levels: the pinned hand ends within 1e-6 m of its pose and the
    elbow, pulled 50 mm sideways, within 1 mm of SLSQP's constrained optimum."""
    kin = lib["panda"]
    q0 = kin.home()
    T0 = kin.forward(q0)
    hand = kin.nodes[-1]
    goal = T0[ELBOW][:3, 3] + [0.0, 0.05, 0.0]
    res = Solver(kin).solve(q0, {hand: T0[hand].copy(), ELBOW: Target(goal, 3, 0, priority=1)})
    T1 = kin.forward(res.q)
    assert np.linalg.norm(T1[hand][:3, 3] - T0[hand][:3, 3]) < 1e-6
    assert np.linalg.norm(T1[hand][:3, :3] - T0[hand][:3, :3]) < 1e-6
    assert np.linalg.norm(T1[ELBOW][:3, 3] - goal) <= best_elbow_distance(kin, goal, q0) + 1e-3
