"""`Solver.step / solve(..., avoid=True)` against the readable reference `collision.step.avoid_step`."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cinegen_app.collision import pack
from cinegen_app.collision.limit import collision_model, solver_for
from cinegen_app.collision.rows import distances_reference
from cinegen_app.collision.step import avoid_step
from cinegen_app.kinematics import Kinematics, Solver
from cinegen_app.model import Obstacle
from cinegen_app.raff.parser import load_raff

from .conftest import ROBOTS

BOX = Obstacle(10, "box", (0.3, 0.4, 0.3), (0.45, 0.0, 0.15))  # top face at z = 0.30
MARGIN, INFLUENCE, XI, CUTOFF = 0.01, 0.05, 0.02, 0.1


def _solver(kin, obstacles=(BOX,)):
    solver = solver_for(kin, collision_margin_m=MARGIN, collision_influence_m=INFLUENCE, collision_xi_m=XI,
                        collision_cutoff_m=CUTOFF)
    collision_model(solver).set_obstacles(list(obstacles))
    return solver


def test_solver_step_matches_the_reference_along_a_drag_into_a_box(panda):
    _, kin, shapes, acm, _ = panda
    solver = _solver(kin)
    model = collision_model(solver)
    assert set(map(tuple, model.matrix.checked)) == set(map(tuple, acm.checked)) or model.matrix.samples != 500
    arrays = pack(kin, model.shapes, [BOX], model.matrix.checked)
    ref = Solver(kin)
    q_a = q_b = kin.home()
    start = kin.forward(q_a)[9][:3, 3]
    down = np.array([0.45, 0.0, 0.15])
    changed = 0
    for i in range(120):
        target = {9: start + min(1.0, (i + 1) / 60) * (down - start)}
        res = solver.step(q_a, target, avoid=True)
        q_a = res.q
        q_b, *_ = avoid_step(ref, arrays, q_b, target, d_influence=INFLUENCE, d_safety=MARGIN, xi=XI,
                             d_cutoff=CUTOFF)
        assert np.allclose(q_a, q_b, atol=1e-9), i
        changed += res.collision.changed
        dist, _ = distances_reference(kin, q_a, arrays)
        # the report's closest pair is the independent numpy minimum (exact below the cutoff)
        assert res.collision.distance == pytest.approx(dist.min(), abs=1e-9)
    assert changed > 10  # the rows did act
    assert res.collision.pair == (9, -1) and res.collision.obstacle == 10
    assert abs(res.collision.distance - MARGIN) < 1e-3
    wa, wb = res.collision.witness_a, res.collision.witness_b
    assert np.linalg.norm(wa - wb) == pytest.approx(res.collision.distance, abs=1e-9)


def test_avoidance_is_on_by_default_only_with_declared_shapes_or_obstacles(panda):
    _, kin, *_ = panda
    solver = solver_for(kin)
    q = kin.home()
    target = {9: kin.forward(q)[9][:3, 3] + [0.0, 0.0, -0.01]}
    assert solver.step(q, target).collision is None  # generated shapes only, no obstacle
    collision_model(solver)  # built (the app builds it with the robot): still off without obstacles
    assert solver.step(q, target).collision is None
    collision_model(solver).set_obstacles([BOX])
    assert solver.step(q, target).collision is not None
    solver.options.avoid_collisions = False
    assert solver.step(q, target).collision is None
    assert solver.step(q, target, avoid=True).collision is not None


def test_solve_with_avoid_stops_outside_the_box_without_it_goes_in(panda):
    _, kin, *_ = panda
    solver = _solver(kin)
    arrays = collision_model(solver).arrays
    inside = {9: np.array([0.45, 0.0, 0.2])}
    free_res = solver.solve(kin.home(), inside, avoid=False)
    assert free_res.converged
    assert distances_reference(kin, free_res.q, arrays)[0].min() < 0.0
    res = solver.solve(kin.home(), inside, avoid=True)
    assert not res.converged
    assert distances_reference(kin, res.q, arrays)[0].min() > MARGIN - 1e-3
    assert np.all(res.q >= kin.limits[:, 0]) and np.all(res.q <= kin.limits[:, 1])


def test_loops_stay_closed_and_limits_hard_with_an_obstacle_under_the_delta():
    robot = next(iter(load_raff(ROBOTS / "minidelta.raff").robots.values()))
    kin = Kinematics(robot)
    q = kin.home()
    poses = kin.forward(q)
    node = max(poses, key=lambda n: -poses[n][2, 3])  # the lowest node: the platform side
    p = poses[node][:3, 3]
    ball = Obstacle(1, "sphere", (0.02,), tuple(p - [0.0, 0.0, 0.1]))
    solver = _solver(kin, [ball])
    arrays = collision_model(solver).arrays
    assert distances_reference(kin, q, arrays)[0].min() > MARGIN  # starts outside every margin
    plain = Solver(kin)
    goal = {node: p - np.array([0.0, 0.0, 0.12])}  # into the ball
    q_free = q
    for _ in range(60):
        res = solver.step(q, goal, avoid=True)
        q = res.q
        assert kin.loop_error(q) < 1e-6
        assert np.all(q >= kin.limits[:, 0] - 1e-12) and np.all(q <= kin.limits[:, 1] + 1e-12)
        assert distances_reference(kin, q, arrays)[0].min() > MARGIN - 1e-3
        q_free = plain.step(q_free, goal).q
    assert distances_reference(kin, q_free, arrays)[0].min() < MARGIN - 1e-3  # without: it goes in


@settings(max_examples=5, deadline=None)
@given(st.integers(0, 2**31))
def test_random_drags_through_the_solver_never_penetrate(panda, seed):
    """Random waypoints (some inside the box, some across the robot), `Solver.step(avoid=True)`:
    every pair stays outside its margin (numpy reference distances, every pair)."""
    _, kin, *_ = panda
    solver = _solver(kin)
    arrays = collision_model(solver).arrays
    rng = np.random.default_rng(seed)
    q = kin.home()
    start = distances_reference(kin, q, arrays)[0]
    for _ in range(4):
        goal = {9: rng.uniform([0.1, -0.5, 0.0], [0.7, 0.5, 0.8])}
        for _ in range(25):
            q = solver.step(q, goal, avoid=True).q
            d = distances_reference(kin, q, arrays)[0]
            # no pair ends inside the margin unless it started there (then it may not approach)
            assert np.all(d >= np.minimum(start, MARGIN) - 1e-3)
            assert d.min() > 0.0


def test_avoiding_solve_restarts_from_collision_free_seeds(panda):
    """Truth: forward kinematics and the independent numpy distances (`distances_reference`). On
    random targets (poses of random configurations, some behind the box), restarts converge on
    more of them than a single descent; every converged answer reaches its target within the
    limits and keeps every checked pair outside the margin."""
    _, kin, _, _, _ = panda
    solver = _solver(kin)
    model = collision_model(solver)
    arrays = pack(kin, model.shapes, [BOX], model.matrix.checked)
    rng = np.random.default_rng(7)
    lo, hi = kin.limits[:, 0], kin.limits[:, 1]
    plain = restarted = 0
    for i in range(12):
        goal = kin.forward(rng.uniform(lo, hi))[9]
        one = solver.solve(kin.home(), {9: goal}, avoid=True)
        res = solver.solve(kin.home(), {9: goal}, avoid=True, restarts=8, seed=i)
        plain += one.status == "converged"
        restarted += res.status == "converged"
        assert res.restarts <= 8 and (res.restarts == 0) == (one.status == "converged")
        if res.status == "converged":
            assert np.all(res.q >= lo - 1e-12) and np.all(res.q <= hi + 1e-12)
            np.testing.assert_allclose(kin.forward(res.q)[9][:3, 3], goal[:3, 3], atol=2e-6)
            dist, _ = distances_reference(kin, res.q, arrays)
            assert dist.min() >= MARGIN - 1e-6
    assert restarted > plain
