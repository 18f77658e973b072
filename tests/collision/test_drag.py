"""Dragging the Panda's hand into a box: it stops at the margin, slides, and nothing penetrates."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cinegen_app.collision import pack
from cinegen_app.collision.rows import distances_reference
from cinegen_app.collision.step import avoid_step
from cinegen_app.kinematics import Solver
from cinegen_app.model import Obstacle

BOX = Obstacle(10, "box", (0.3, 0.4, 0.3), (0.45, 0.0, 0.15))  # top face at z = 0.30
MARGIN, INFLUENCE, XI = 0.01, 0.05, 0.02


def _setup(panda):
    _, kin, shapes, acm, _ = panda
    arrays = pack(kin, shapes, [BOX], acm.checked)
    return kin, Solver(kin), arrays


def _hand_box(kin, arrays, q):
    dist, _ = distances_reference(kin, q, arrays)
    hand = [k for k in range(arrays.n_pairs) if arrays.ptype[k] == 1 and arrays.pnode[k, 0] == 9]
    return float(dist[hand].min()), dist


@pytest.mark.parametrize("cutoff", [np.inf, 0.1])  # every pair / pairs within 100 mm
def test_hand_stops_at_the_margin_then_slides(panda, cutoff):
    kin, solver, arrays = _setup(panda)
    q = kin.home()
    start = kin.forward(q)[9][:3, 3]
    down = np.array([0.45, 0.0, 0.15])  # inside the box
    for i in range(150):
        target = start + min(1.0, (i + 1) / 60) * (down - start)
        q, *_ = avoid_step(solver, arrays, q, {9: target}, d_influence=INFLUENCE, d_safety=MARGIN, xi=XI,
                           d_cutoff=cutoff)
        d, dist = _hand_box(kin, arrays, q)
        assert dist.min() > 0.0  # nothing ever penetrates (independent numpy distances)
    assert abs(d - MARGIN) < 1e-3  # stopped at the margin, within 1 mm
    x_before = kin.forward(q)[9][:3, 3]
    # now drag sideways while still pressing down: the hand slides along the top face
    for i in range(100):
        target = down + np.array([0.0, 0.15 * min(1.0, (i + 1) / 50), 0.0])
        q, *_ = avoid_step(solver, arrays, q, {9: target}, d_influence=INFLUENCE, d_safety=MARGIN, xi=XI,
                           d_cutoff=cutoff)
        d, dist = _hand_box(kin, arrays, q)
        assert dist.min() > 0.0
    x_after = kin.forward(q)[9][:3, 3]
    assert x_after[1] - x_before[1] > 0.1  # slid by more than 10 cm
    assert abs(d - MARGIN) < 1e-3
    assert np.all(q >= kin.limits[:, 0]) and np.all(q <= kin.limits[:, 1])


@settings(max_examples=5, deadline=None)
@given(st.integers(0, 2**31))
def test_random_drags_never_penetrate(panda, seed):
    kin, solver, arrays = _setup(panda)
    rng = np.random.default_rng(seed)
    q = kin.home()
    for _ in range(4):  # four random waypoints, some inside the box, some across the robot
        goal = rng.uniform([0.1, -0.5, 0.0], [0.7, 0.5, 0.8])
        for _ in range(25):
            q, *_ = avoid_step(solver, arrays, q, {9: goal}, d_influence=INFLUENCE, d_safety=MARGIN, xi=XI)
            assert _hand_box(kin, arrays, q)[1].min() > 0.0
