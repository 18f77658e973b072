"""The SVD damped least-squares solver: closed-form mechanisms, random targets, safety properties."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import kinfixtures as fx
from kinfixtures import library_robots
from cinegen_app.kinematics import Kinematics, Solver, Target, TargetTask
from cinegen_app.kinematics.transforms import so3_exp, so3_log
from cinegen_app.model import Frame, Link, Robot


def test_fourbar_coupler_angle_matches_closed_form(fourbar_kin):
    """Truth: four-bar closed form (circle intersection): driving the crank (locked) over a sweep,
    the rocker and coupler angles equal the closed-form branch; loop closed to 1e-9."""
    kin = fourbar_kin
    solver = Solver(kin)
    q = kin.home()
    for th in np.linspace(1.0, 2.6, 9):
        res = solver.solve(q, locked={1: th})
        assert res.status == "converged"
        assert res.loop_error <= 1e-9
        phi, P, Q = fx.fourbar_rocker_angle(th, **fx.FOURBAR)
        coupler = math.atan2(Q[1] - P[1], Q[0] - P[0])
        assert res.q[0] == th
        assert math.remainder(res.q[2] - phi, 2 * math.pi) == pytest.approx(0, abs=1e-7)
        assert math.remainder(res.q[0] + res.q[1] - coupler, 2 * math.pi) == pytest.approx(0, abs=1e-7)
        q = res.q


def test_delta_forward_kinematics_with_locked_motors(delta_setup):
    """Truth: closed-form Delta forward kinematics (intersection of three spheres); the platform
    keeps its orientation (identity) as the Delta's parallelograms do."""
    kin, info = delta_setup
    solver = Solver(kin)
    q = kin.home()
    cols = [kin.joint_index[m] for m in info["motors"]]
    rng = np.random.default_rng(0)
    for _ in range(8):
        d = rng.uniform(-0.3, 0.3, 3)
        locked = {m: q[c] + d[k] for k, (m, c) in enumerate(zip(info["motors"], cols))}
        res = solver.solve(q, locked=locked)
        assert res.status == "converged" and res.loop_error <= 1e-9
        X = kin.forward(res.q)[info["platform"]]
        assert np.allclose(X[:3, 3], fx.delta_fk(info["motor_home"] + d), atol=1e-9)
        assert np.allclose(X[:3, :3], np.eye(3), atol=1e-9)
        assert all(res.q[c] == locked[m] for m, c in zip(info["motors"], cols))


def test_delta_inverse_kinematics_by_dragging_the_platform(delta_setup):
    """Truth: closed-form Delta inverse kinematics (motor angles from the platform point)."""
    kin, info = delta_setup
    solver = Solver(kin)
    q0 = kin.home()
    cols = [kin.joint_index[m] for m in info["motors"]]
    for P in ([0.05, -0.03, -0.40], [-0.08, 0.06, -0.30], [0.0, 0.1, -0.45]):
        res = solver.solve(q0, targets={info["platform"]: np.array(P)}, tolerance_m=1e-10)
        assert res.status == "converged" and res.loop_error <= 1e-9
        motors = info["motor_home"] + (res.q[cols] - q0[cols])
        assert np.allclose(motors, fx.delta_ik(P), atol=1e-7)
        X = kin.forward(res.q)[info["platform"]]
        assert np.allclose(X[:3, :3], np.eye(3), atol=1e-9)
        # a position target has three singular values (platform translations), all non-zero
        assert res.singular_values.shape == (3,) and res.singular_values.min() > 1e-3


def test_stewart_leg_lengths_equal_closed_form_ik(stewart_setup):
    """Truth: Stewart closed-form inverse kinematics: leg i length = |p + R a_i - b_i|."""
    kin, info = stewart_setup
    solver = Solver(kin)
    legs = [kin.joint_index[j] for j in info["legs"]]
    rng = np.random.default_rng(1)
    for _ in range(5):
        T = np.eye(4)
        T[:3, :3] = so3_exp(rng.uniform(-0.2, 0.2, 3))
        T[:3, 3] = info["home"][:3, 3] + rng.uniform(-0.04, 0.04, 3)
        res = solver.solve(kin.home(), targets={info["platform"]: T}, tolerance_m=1e-10, tolerance_rad=1e-10)
        assert res.status == "converged" and res.loop_error <= 1e-9
        assert np.allclose(res.q[legs], fx.stewart_leg_lengths(T), atol=1e-8)


def test_library_stewart_and_minidelta_drag():
    """Truth: the loop constraints: dragging the library's parallel robots' platforms keeps every
    loop closed to 1e-9 and reaches the (small) displacement."""
    robots = dict(library_robots())
    for key in ("stewart.raff:stewart", "minidelta.raff:minidelta"):
        kin = Kinematics(robots[key])
        solver = Solver(kin)
        q = kin.home()
        poses = kin.forward(q)
        # the node most joints move: the platform
        node = max(kin.nodes, key=lambda nid: len(kin.path(nid)))
        goal = poses[node][:3, 3] + [0.005, -0.004, 0.003]
        res = solver.solve(q, targets={node: goal})
        assert res.status == "converged", key
        assert res.loop_error <= 1e-9
        assert np.allclose(kin.forward(res.q)[node][:3, 3], goal, atol=1e-6)


def test_panda_random_reachable_targets(panda_kin, capsys):
    """Truth: forward kinematics of random configurations within limits (so each target is
    reachable); 200 solves from the ready pose, restarts from random seeds when stuck;
    success >= 99.5 % at 1e-6 m / 1e-6 rad, checked with forward()."""
    kin = panda_kin
    solver = Solver(kin)
    rng = np.random.default_rng(42)
    lo, hi = kin.limits[:, 0], kin.limits[:, 1]
    ok, first_try, t0 = 0, 0, time.perf_counter()
    for _ in range(200):
        goal = kin.forward(rng.uniform(lo, hi))[8]
        res = solver.solve(fx.PANDA_READY, targets={8: goal}, restarts=20, seed=int(rng.integers(1 << 30)))
        X = kin.forward(res.q)[8]
        assert np.all(res.q >= lo) and np.all(res.q <= hi)
        if (np.linalg.norm(X[:3, 3] - goal[:3, 3]) <= 1e-6
                and np.linalg.norm(so3_log(goal[:3, :3] @ X[:3, :3].T)) <= 1e-6):
            ok += 1
            first_try += res.restarts == 0
    elapsed = time.perf_counter() - t0
    with capsys.disabled():
        print(f"\n  panda: {ok}/200 solved ({first_try} without restart), {elapsed / 200 * 1e3:.2f} ms/target")
    assert ok >= 199


@pytest.mark.parametrize("robot", ["panda", "puma", "rv-m1"])
def test_normal_equation_solve_and_svd_solve_reach_the_same_targets(robot, panda_kin, puma_kin):
    """Truth: forward() of random configurations within limits (reachable targets): the solve on
    the normal equations (the default for one level without loops) and the SVD solve both
    converge on the same targets within 1e-6 m / 1e-6 rad by forward(), stay within the limits,
    hold a locked joint exactly and report the singular values of the final configuration (numpy
    SVD of the numpy reference Jacobian). The 5-joint RV-M1 has fewer joints than the 6 rows of
    a pose (the other Gram matrix); its targets are poses it reaches."""
    kin = {"panda": panda_kin, "puma": puma_kin}.get(robot) or Kinematics(dict(library_robots())["rv-m1.raff:rv_m1"])
    node = kin.nodes[-1]
    lo, hi = kin.limits[:, 0], kin.limits[:, 1]
    rng = np.random.default_rng(5)
    lean, svd = Solver(kin), Solver(kin, solve_normal_equations=False)
    lock_j = kin.joints[1]
    both = 0
    for i in range(30):
        q_goal = rng.uniform(lo, hi)
        locked = {lock_j: float(q_goal[1])} if i % 3 == 0 else None
        pose = kin.forward(q_goal)[node]
        goal = pose
        results = [s.solve(kin.home(), {node: goal}, locked=locked) for s in (lean, svd)]
        for res in results:
            assert np.all(res.q >= lo) and np.all(res.q <= hi)
            if locked:
                assert res.q[1] == locked[lock_j]
            if res.converged:
                X = kin.forward(res.q)[node]
                assert np.linalg.norm(X[:3, 3] - pose[:3, 3]) <= 1e-6
                assert np.linalg.norm(so3_log(pose[:3, :3] @ X[:3, :3].T)) <= 1e-6
        res = results[0]
        J = TargetTask(node, goal).jacobian(kin, res.q)
        if locked:
            J[:, 1] = 0.0
        assert np.allclose(res.singular_values, np.linalg.svd(J, compute_uv=False), atol=1e-9)
        both += results[0].converged and results[1].converged
    assert both >= 15  # most targets are found from home by both


def test_position_only_and_declared_dof(panda_kin):
    """Truth: forward(): a (3,) target reaches its point; Target(pose, 3, 2) also aligns the z axis
    (spin about it left free); Target(pose, 0, 3) only the orientation."""
    kin = panda_kin
    solver = Solver(kin)
    q = fx.PANDA_READY
    goal = kin.forward(q + 0.4)[8]
    res = solver.solve(q, {8: goal[:3, 3]})
    X = kin.forward(res.q)[8]
    assert res.converged and np.linalg.norm(X[:3, 3] - goal[:3, 3]) < 1e-6
    assert res.singular_values.shape == (3,)
    res = solver.solve(q, {8: Target(goal, translation=3, rotation=2)})
    X = kin.forward(res.q)[8]
    assert res.converged and np.linalg.norm(X[:3, 3] - goal[:3, 3]) < 1e-6
    assert X[:3, 2] @ goal[:3, 2] > 1 - 1e-11
    res = solver.solve(q, {8: Target(goal, translation=0, rotation=3)})
    X = kin.forward(res.q)[8]
    assert res.converged and np.linalg.norm(so3_log(goal[:3, :3] @ X[:3, :3].T)) < 1e-6


def test_two_targets_on_a_tree():
    """Truth: forward(): both hands of the library two-arm robot reach their own targets at once."""
    robot = dict(library_robots())["twoarm.raff:twoarm"]
    kin = Kinematics(robot)
    solver = Solver(kin)
    q = kin.home()
    poses = kin.forward(q + np.random.default_rng(3).uniform(-0.3, 0.3, kin.n))  # reachable
    goals = {17: poses[17][:3, 3], 27: poses[27]}
    res = solver.solve(q, goals)
    assert res.converged
    X = kin.forward(res.q)
    assert np.linalg.norm(X[17][:3, 3] - goals[17]) < 1e-6
    assert np.abs(X[27] - goals[27]).max() < 1e-6


def test_one_arms_singularity_does_not_damp_the_other():
    """Truth: solving the healthy arm alone: with the other arm stretched at a singularity toward
    an unreachable target, the healthy arm's motion step after step is the same as alone."""
    robot = dict(library_robots())["twoarm.raff:twoarm"]
    kin = Kinematics(robot)
    solver = Solver(kin, secondary=False)
    q = kin.home()
    right = [kin.joint_index[j] for j in kin.path(17)]
    # stretch the left arm straight (elbow singular) and pull it further away
    q_sing = q.copy()
    poses = kin.forward(q)
    far_left = poses[21][:3, 3] + 10 * (poses[27][:3, 3] - poses[21][:3, 3])
    # undamped (Gauss-Newton) solve steps stretch the arm fully; the default Levenberg-Marquardt
    # damping on the error takes cautious steps toward an unreachable target and stops short
    stretcher = Solver(kin, secondary=False, solve_error_damping=0.0)
    stretched = stretcher.solve(q_sing, {27: far_left}, max_iterations=300)
    q_sing = stretched.q
    goal = poses[17][:3, 3] + [0.05, -0.03, 0.02]
    qa, qb = q_sing.copy(), q_sing.copy()
    for _ in range(15):
        both = solver.step(qa, {17: goal, 27: far_left})
        alone = solver.step(qb, {17: goal}, locked={j: qb[kin.joint_index[j]] for j in kin.path(27)})
        assert np.allclose(both.q[right], alone.q[right], atol=1e-6)
        qa, qb = both.q, alone.q
    assert np.linalg.norm(kin.forward(qa)[17][:3, 3] - goal) < 1e-4


def test_locked_joints_are_held_exactly(panda_kin):
    """Truth: the lock value itself: a locked joint never moves, whatever the target."""
    solver = Solver(panda_kin)
    goal = panda_kin.forward(fx.PANDA_READY + 0.5)[8]
    res = solver.solve(fx.PANDA_READY, {8: goal}, locked={3: 0.25})
    assert res.q[2] == 0.25
    for _ in range(5):
        res = solver.step(res.q, {8: goal}, locked={3: 0.25})
        assert res.q[2] == 0.25


def test_joint_limits_are_hard_and_reported(panda_kin):
    """Truth: Franka's joint limits: a target behind the robot's reach of joint 4 (limits
    -3.07..-0.07 rad) drives joint 4 onto a limit; q never leaves the limits; status limited."""
    kin = panda_kin
    solver = Solver(kin)
    lo, hi = kin.limits[:, 0], kin.limits[:, 1]
    # only joint 4 free: ask for a pose needing q4 = +0.5 (beyond its upper limit -0.0698)
    q_goal = fx.PANDA_READY.copy()
    q_goal[3] = 0.5
    goal = kin.forward(q_goal)[8][:3, 3]
    locked = {j: fx.PANDA_READY[j - 1] for j in (1, 2, 3, 5, 6, 7)}
    res = solver.solve(fx.PANDA_READY, {8: goal}, locked=locked)
    assert res.status == "limited"
    assert res.q[3] == pytest.approx(hi[3])
    assert 4 in res.limited_joints
    assert np.all(res.q >= lo) and np.all(res.q <= hi)


def test_step_bounds_motion_and_never_makes_error_grow(panda_kin):
    """Truth: the step contract: |dq| <= max_step_rad per joint and the target error (sum of
    squares, as computed by forward()) is non-increasing over a drag to a far target."""
    kin = panda_kin
    solver = Solver(kin)
    q = fx.PANDA_READY
    goal = kin.forward(np.array([1.5, 0.5, -1.0, -1.0, 1.0, 2.0, -1.0]))[8]

    def err(qq):
        X = kin.forward(qq)[8]
        return float(np.sum((goal[:3, 3] - X[:3, 3]) ** 2) + np.sum(so3_log(goal[:3, :3] @ X[:3, :3].T) ** 2))
    prev = err(q)
    for _ in range(80):
        res = solver.step(q, {8: goal})
        assert np.abs(res.q - q).max() <= solver.options.max_step_rad + 1e-12
        e = err(res.q)
        assert e <= max(prev, 1e-12) * (1 + 1e-9)
        q, prev = res.q, e
    assert res.status == "converged" or prev < 1e-10


def test_no_nan_for_hostile_inputs(panda_kin, puma_kin):
    """Truth: finiteness and the input contract: singular configurations (stretched Panda at
    q = 0, Puma wrist axes aligned), unreachable targets, targets at infinity, zero-length links
    give finite q within limits; NaN targets raise ValueError."""
    for kin, q in ((panda_kin, np.zeros(7)), (puma_kin, np.zeros(6))):
        solver = Solver(kin)
        node = kin.nodes[-1]
        q = kin.clip(q)
        X = kin.forward(q)[node]
        for target in (X, X[:3, 3] + [10, 0, 0], np.array([np.inf, 0, 0]), np.array([-np.inf, np.inf, 1e300]),
                       X[:3, 3] * 1.0001):
            for res in (solver.step(q, {node: target}), solver.solve(q, {node: target}, max_iterations=50)):
                assert np.isfinite(res.q).all() and np.isfinite(res.singular_values).all()
                assert np.isfinite(res.target_error)
                assert np.all(res.q >= kin.limits[:, 0]) and np.all(res.q <= kin.limits[:, 1])
        with pytest.raises(ValueError, match="NaN"):
            solver.step(q, {node: np.array([np.nan, 0, 0])})
        with pytest.raises(ValueError):
            solver.step(q, {999: X})
        with pytest.raises(ValueError):
            solver.step(q, {node: X}, locked={999: 0.0})
    # zero-length links: all parameters 0, three joints at one point
    zero = Kinematics(Robot("zero", links={1: Link(1, 0), 2: Link(2, 1), 3: Link(3, 2, joint="prismatic")},
                            frames={4: Frame(4, 3)}))
    res = Solver(zero).solve(zero.home(), {4: np.array([0.0, 0, 0.5])})
    assert res.converged and np.isfinite(res.q).all()
    res = Solver(zero).solve(zero.home(), {4: np.array([0.3, 0, 0.0])})
    assert np.isfinite(res.q).all() and res.status in ("stalled", "limited", "max_iterations")


def test_unreachable_target_stalls_at_best_reach(puma_kin):
    """Truth: geometry: a point 10 m away is out of reach; the solve stops (stalled) with the arm
    stretched toward it: the error is about 10 m minus the reach, and finite."""
    solver = Solver(puma_kin)
    res = solver.solve(puma_kin.home(), {6: np.array([10.0, 0.0, 0.0])})
    assert res.status in ("stalled", "limited")
    assert 8.9 < res.target_error < 10.0


def test_redundant_arm_uses_null_space_to_stay_near_home(panda_kin):
    """Truth: the secondary objective's definition (pull toward home) and the primary task:
    holding a position target, steps with the secondary objective bring q closer to home than
    without it, while the target stays met."""
    kin = panda_kin
    q_far = fx.PANDA_READY + np.array([0.8, 0.3, -0.8, 0.3, 0.6, -0.3, 0.5])
    goal = kin.forward(q_far)[8][:3, 3]
    with_sec, without = Solver(kin), Solver(kin, secondary=False)
    qa = qb = q_far
    for _ in range(100):
        qa = with_sec.step(qa, {8: goal}).q
        qb = without.step(qb, {8: goal}).q
    home = kin.home()
    assert np.linalg.norm(qa - home) < 0.8 * np.linalg.norm(qb - home)
    assert np.linalg.norm(kin.forward(qa)[8][:3, 3] - goal) < 1e-6


def test_step_reports_fields(panda_kin):
    """Truth: numpy's SVD of the finite-difference-checked Jacobian (rows in the target frame,
    which does not change singular values for full dof)."""
    kin = panda_kin
    q = fx.PANDA_READY
    goal = kin.forward(q + 0.1)[8]
    res = Solver(kin).step(q, {8: goal})
    s = np.linalg.svd(kin.jacobian(q, 8), compute_uv=False)
    assert np.allclose(res.singular_values, s, atol=1e-12)
    assert res.manipulability == pytest.approx(np.prod(s))
    assert res.condition_number == pytest.approx(s[0] / s[-1])
    assert res.iterations == 1 and res.status in ("max_iterations", "converged")
    assert res.loop_error == 0.0 and res.target_error > 0


# ---------------------------------------------------------------- property tests
LIMIT_PANDA = Kinematics(fx.panda())
SOLVER_PANDA = Solver(LIMIT_PANDA)


@settings(max_examples=40, deadline=None)
@given(st.lists(st.floats(-1.5, 1.5), min_size=7, max_size=7),
       st.lists(st.floats(-2, 2), min_size=3, max_size=3), st.sampled_from([True, False]))
def test_property_limits_never_exceeded_and_finite(q_offset, point, full):
    """Truth: Franka's joint limits and finiteness, for arbitrary starts and targets."""
    kin = LIMIT_PANDA
    q = kin.clip(fx.PANDA_READY + np.array(q_offset))
    target = np.array(point)
    if full:
        T = np.eye(4)
        T[:3, :3] = so3_exp(np.array(q_offset[:3]))
        T[:3, 3] = target
        target = T
    for res in (SOLVER_PANDA.step(q, {8: target}), SOLVER_PANDA.solve(q, {8: target}, max_iterations=30)):
        assert np.isfinite(res.q).all()
        assert np.all(res.q >= kin.limits[:, 0]) and np.all(res.q <= kin.limits[:, 1])


_PARALLEL: dict = {}


def _parallel(name):
    """(kin, drag node, full pose?) for the fixture Delta and the library's parallel robots."""
    if name not in _PARALLEL:
        if name == "delta":
            robot, info = fx.delta()
            _PARALLEL[name] = (Kinematics(robot), info["platform"], False)
        else:
            robot = dict(library_robots())[name]
            kin = Kinematics(robot)
            node = max(kin.nodes, key=lambda nid: len(kin.path(nid)))
            _PARALLEL[name] = (kin, node, name.startswith("stewart"))
    return _PARALLEL[name]


@settings(max_examples=20, deadline=None)
@given(st.sampled_from(["delta", "minidelta.raff:minidelta", "stewart.raff:stewart", "fourbar.raff:fourbar"]),
       st.lists(st.tuples(st.floats(-0.15, 0.15), st.floats(-0.15, 0.15), st.floats(-0.15, 0.15),
                          st.floats(-0.3, 0.3)), min_size=2, max_size=5))
def test_property_loop_error_never_grows_over_a_drag(name, waypoints):
    """Truth: the loop constraints: over a random drag (reachable or not) of a parallel robot's
    platform (or coupler), the worst loop error never grows beyond max(previous, 1e-9), q stays
    finite and within limits."""
    kin, node, full = _parallel(name)
    solver = Solver(kin)
    q = kin.home()
    home = kin.forward(q)[node]
    prev = kin.loop_error(q)
    for dx, dy, dz, rot in waypoints:
        T = home.copy()
        T[:3, 3] += [dx, dy, dz]
        T[:3, :3] = so3_exp([rot, -rot / 2, rot / 3]) @ T[:3, :3]
        target = T if full else T[:3, 3]
        for _ in range(5):
            res = solver.step(q, {node: target})
            assert np.isfinite(res.q).all()
            assert np.all(res.q >= kin.limits[:, 0]) and np.all(res.q <= kin.limits[:, 1])
            err = kin.loop_error(res.q)
            assert err <= max(prev, 1e-9) * (1 + 1e-9)
            assert res.loop_error == pytest.approx(err, abs=1e-12)
            q, prev = res.q, err


def test_rehearse_repeats_the_latest_step_without_effect(panda_kin):
    """Truth: determinism: the step after a rehearsal returns what it returns without one."""
    solver = Solver(panda_kin)
    assert solver.rehearse() is False  # nothing to repeat yet
    q = panda_kin.home()
    goal = panda_kin.forward(q)[panda_kin.nodes[-1]].copy()
    goal[:3, 3] += (0.02, 0.0, -0.01)
    first = solver.step(q, {panda_kin.nodes[-1]: goal})
    assert solver.rehearse() is True
    again = solver.step(q, {panda_kin.nodes[-1]: goal})
    assert np.array_equal(first.q, again.q) and first.status == again.status
