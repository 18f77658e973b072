"""The simulated robot's link shaping (latency, jitter, loss) and its effort / temperature model."""

from __future__ import annotations

import math

import numpy as np
import pytest
from robot_helpers import panda

from cinegen_app.robot.drivers.sim import DelayLine, SimulatedRobot
from cinegen_app.robot.sim_model import GRAVITY, JointTelemetry, gravity_load


def test_delay_line_jitter_keeps_order_and_bounds_and_loss_drops_the_fraction():
    lat, jit, loss, n = 0.3, 0.1, 0.05, 20000
    line = DelayLine(lat, jit, loss, seed=3)
    for i in range(n):
        line.put(i * 0.01, (i, i * 0.01))
    out = []
    t = 0.0
    while len(out) < n - line.dropped:
        t += 0.01
        out += [(i, t0, t) for i, t0 in line.take(t)]
    ids = [i for i, _, _ in out]
    assert ids == sorted(ids)  # never reordered
    delays = np.array([t1 - t0 for _, t0, t1 in out])
    assert delays.min() >= lat - jit / 2 - 1e-9 and delays.max() <= lat + jit / 2 + 0.01 + 1e-9
    assert delays.max() - delays.min() > 0.8 * jit  # the jitter is there
    sd = math.sqrt(n * loss * (1 - loss))  # binomial
    assert abs(line.dropped - n * loss) < 5 * sd
    with pytest.raises(ValueError, match="loss"):
        DelayLine(0.1, 0.0, 1.0)
    with pytest.raises(ValueError, match="jitter"):
        DelayLine(0.1, -1.0)


def test_gravity_load_matches_the_jacobians():
    """dV/dq by finite differences of the FK against sum over links of m g (dz/dq) from the
    analytic Jacobians (`kin.jacobian`, linear z row)."""
    _, kin, limits = panda()
    tau = gravity_load(kin)
    rng = np.random.default_rng(1)
    for _ in range(3):
        q = rng.uniform(limits.lower, limits.upper)
        truth = np.zeros(limits.n)
        for node in range(np.asarray(kin.forward_array(q)).shape[0]):
            J = np.asarray(kin.jacobian(q, node))
            truth += 1.0 * GRAVITY * J[2]
        np.testing.assert_allclose(tau(q), truth, atol=1e-4)


def test_temperature_is_first_order_in_the_effort_squared():
    model = JointTelemetry([True, True], thermal_time=2.0)
    model.gravity = lambda q: np.array([10.0, 0.0])  # joint 1 held against 10 N·m
    dt, t = 0.01, 0.0
    while t < 3.0 - 1e-9:
        model.step(np.zeros(2), np.zeros(2), dt)
        t += dt
    steady = 25.0 + 0.1 * 100.0
    assert model.temperature[0] == pytest.approx(steady + (25.0 - steady) * math.exp(-3.0 / 2.0), rel=1e-9)
    assert model.temperature[1] == pytest.approx(25.0)
    np.testing.assert_allclose(model.effort, [10.0, 0.0])
    hot = model.temperature[0]
    model.gravity = lambda q: np.zeros(2)
    model._g_q = None
    for _ in range(200):  # unloaded for 2 s: cools toward ambient
        model.step(np.ones(2), np.zeros(2), dt)
    assert model.temperature[0] == pytest.approx(25.0 + (hot - 25.0) * math.exp(-1.0), rel=1e-9)


def test_simulated_robot_reports_effort_temperature_and_ack():
    _, kin, limits = panda()
    robot = SimulatedRobot(limits, kin.home(), gravity_load(kin), thermal_time=1.0)
    st = robot.step(0.0, 0.0)
    assert st.ack is None  # no command taken yet
    np.testing.assert_allclose(st.effort, gravity_load(kin)(kin.home()), atol=1e-9)
    from cinegen_app.robot.messages import JointState
    robot.command(JointState(0.0, limits.names, kin.home() + 0.05, np.zeros(limits.n), 77))
    prev = st
    for i in range(30):  # still accelerating
        prev, st = st, robot.step(0.01 * (i + 1), 0.01)
    assert st.ack == 77 and np.any(st.velocity != prev.velocity)
    # moving: inertia * acceleration + damping * velocity + gravity
    g = gravity_load(kin)(st.position)
    np.testing.assert_allclose(st.effort, 0.5 * (st.velocity - prev.velocity) / 0.01 + 2.0 * st.velocity + g,
                               atol=1e-6)
    for i in range(100):
        st = robot.step(0.3 + 0.01 * (i + 1), 0.01)
    g = gravity_load(kin)(st.position)
    hot = int(np.argmax(np.abs(g)))
    assert st.temperature[hot] == pytest.approx(st.temperature.max()) and st.temperature[hot] > 25.0 + 5.0
