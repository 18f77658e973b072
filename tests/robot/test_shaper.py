"""The command shaper against closed forms: limits never exceeded, reachable targets reached without overshoot."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from cinegen_app.robot.shaper import Shaper, braking_speed

EPS = 1e-9

joint = st.tuples(st.floats(0.05, 3.0), st.floats(0.1, 10.0), st.floats(0.2, 4.0))  # vmax, amax, half range
stream = st.lists(st.tuples(st.floats(-1.5, 1.5), st.integers(1, 60)), min_size=1, max_size=12)


def check_limits(sh, prev_v, pos_before, pos, vel, dt):
    assert np.all(np.abs(vel) <= sh.vmax * (1 + EPS)), "velocity limit"
    assert np.all(np.abs(vel - prev_v) <= sh.amax * dt * (1 + EPS) + 1e-12), "acceleration limit"
    assert np.all(pos >= sh.lower - 1e-12) and np.all(pos <= sh.upper + 1e-12), "position limit"
    np.testing.assert_allclose((pos - pos_before) / dt, vel, atol=1e-9)  # the message is self-consistent


@settings(max_examples=150, deadline=None)
@given(st.lists(joint, min_size=1, max_size=4), st.lists(stream, min_size=4, max_size=4),
       st.sampled_from([0.01, 0.002, 0.02]))
def test_random_target_streams_never_exceed_limits(joints, streams, dt):
    vmax = np.array([j[0] for j in joints])
    amax = np.array([j[1] for j in joints])
    half = np.array([j[2] for j in joints])
    sh = Shaper(vmax, amax, -half, half)
    n = len(joints)
    # targets far outside the limits too (scaled by 3): they must be clipped, never followed
    segs = [[(f * 3 * half[i], k) for f, k in streams[i]] for i in range(n)]
    length = max(sum(k for _, k in s) for s in segs)
    targets = np.zeros((length, n))
    for i, s in enumerate(segs):
        col = np.concatenate([np.full(k, g) for g, k in s])
        targets[:, i] = np.pad(col, (0, length - len(col)), mode="edge")
    for g in targets:
        v0, x0 = sh.velocity.copy(), sh.position.copy()
        pos, vel = sh.step(g, dt)
        check_limits(sh, v0, x0, pos, vel, dt)


def rest_to_rest_time(d, vmax, amax):
    """Closed-form minimum time of a rest-to-rest move of length d (bang-bang, velocity cap)."""
    if d >= vmax * vmax / amax:
        return d / vmax + vmax / amax
    return 2.0 * math.sqrt(d / amax)


@settings(max_examples=150, deadline=None)
@given(st.floats(0.05, 3.0), st.floats(0.1, 10.0), st.floats(-2.0, 2.0), st.sampled_from([0.01, 0.002]))
def test_reachable_target_reached_in_near_minimum_time_without_overshoot(vmax, amax, goal, dt):
    sh = Shaper([vmax], [amax], [-2.0], [2.0])
    t_min = rest_to_rest_time(abs(goal), vmax, amax)
    steps = 0
    while abs(sh.position[0] - goal) > 1e-12 or sh.velocity[0] != 0.0:
        sh.step([goal], dt)
        steps += 1
        # never past the target: the sign of the remaining distance never flips
        assert (goal - sh.position[0]) * goal >= -1e-12, f"overshoot at step {steps}"
        assert steps * dt <= t_min + 3 * dt + 1e-9, f"slower than the closed-form minimum {t_min:.4f} s"
    assert steps * dt >= t_min - 2 * dt - 1e-9  # nor faster than physics allows


@settings(max_examples=100, deadline=None)
@given(st.floats(0.05, 3.0), st.floats(0.1, 10.0), st.floats(0.0, 1.0), st.sampled_from([0.01, 0.002]))
def test_stop_decelerates_within_limits_to_standstill(vmax, amax, frac, dt):
    sh = Shaper([vmax], [amax])
    goal = 100.0
    for _ in range(int(frac * (vmax / amax) / dt) + 1):  # accelerate for a while
        sh.step([goal], dt)
    v_stop, x_stop = abs(sh.velocity[0]), sh.position[0]
    sh.stop()
    ticks = 0
    while sh.velocity[0] != 0.0:
        v0, x0 = sh.velocity.copy(), sh.position.copy()
        pos, vel = sh.step([goal], dt)  # the target is ignored while stopping
        check_limits(sh, v0, x0, pos, vel, dt)
        assert abs(vel[0]) <= abs(v0[0]) + 1e-15, "speed grew while stopping"
        ticks += 1
        assert ticks <= math.ceil(v_stop / (amax * dt)) + 1
    # stopping distance: the closed form v^2/(2a) plus at most one tick of travel
    assert sh.position[0] - x_stop <= v_stop ** 2 / (2 * amax) + v_stop * dt + 1e-12
    for _ in range(10):  # latched: holds
        sh.step([goal], dt)
    assert sh.velocity[0] == 0.0


def test_resync_restarts_from_measured_without_jump():
    sh = Shaper([1.0, 1.0], [2.0, 2.0], [-3, -3], [3, 3])
    for _ in range(200):
        sh.step([2.0, -2.0], 0.01)
    measured = np.array([0.3, -0.4])
    sh.resync(measured)
    assert sh.at_rest
    pos, vel = sh.step([2.0, -2.0], 0.01)
    # the first command after resync is at most one tick of the acceleration limit away
    assert np.all(np.abs(pos - measured) <= 2.0 * 0.01 * 0.01 + 1e-15)
    assert np.all(np.abs(vel) <= 2.0 * 0.01 + 1e-15)


def test_ik_jump_becomes_a_limited_transition():
    sh = Shaper([0.5], [1.0], [-4], [4])
    sh.step([0.0], 0.01)
    deltas = []
    for _ in range(800):  # pi / 0.5 rad/s + 0.5 s of acceleration = 6.8 s
        before = sh.position[0]
        sh.step([math.pi], 0.01)  # a wrist flip: the target jumps by pi
        deltas.append(sh.position[0] - before)
    assert max(deltas) <= 0.5 * 0.01 + 1e-12
    assert abs(sh.position[0] - math.pi) < 1e-9


def test_braking_speed_is_the_discrete_braking_curve():
    """Simulating the brake from braking_speed(d) covers exactly d (the closed form is exact)."""
    rng = np.random.default_rng(1)
    for _ in range(200):
        d, a, dt = rng.uniform(0, 3), rng.uniform(0.1, 10), rng.choice([0.01, 0.002])
        v = float(braking_speed(d, a, dt))
        travelled, u = v * dt, v
        while u > 0:
            u = max(u - a * dt, 0.0)
            travelled += u * dt
        assert travelled == pytest_approx(d)


def pytest_approx(x):
    import pytest
    return pytest.approx(x, rel=1e-9, abs=1e-12)


def test_limits_outside_target_are_clipped_and_reported():
    sh = Shaper([1.0], [1.0], [-0.5], [0.5])
    for _ in range(400):
        sh.step([2.0], 0.01)
    assert sh.clipped[0]
    assert sh.position[0] == pytest_approx(0.5)
