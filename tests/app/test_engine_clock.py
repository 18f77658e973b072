"""The engine's injected clock (`Engine(clock=...)`): every time it reads, and its thread's waits.

Truths: the clock's own readings (a step that moves the clock by 3 ms is timed 3 ms), the
constants' definitions (IDLE_AFTER_S), the requested rate times the time driven (ticks counted
by the solver, at the instants the clock gives), and the documented wake contract (a wake ticks
at once and the schedule goes on a period after that tick).
"""

from __future__ import annotations

import time
from types import SimpleNamespace

import numpy as np
import pytest

from cinegen_app.engine import Engine
from cinegen_app.engine.core import RealClock
from cinegen_app.engine.stats import IDLE_AFTER_S
from cinegen_app.sensors.base import Reading, Sensor
from fake_clock import FakeClock


class FlatKin:
    joints = [1, 2, 3]

    def home(self):
        return np.zeros(3)

    def forward(self, q):
        return {k: np.eye(4) for k in range(4)}


class TimedSolver:
    """Keeps q; records the clock at each step, then moves a callable clock on by `cost` s."""

    def __init__(self, read, advance=None, cost=0.0, status="max_iterations"):
        self.read, self.advance, self.cost, self.status = read, advance, cost, status
        self.at: list[float] = []

    def step(self, q, targets, locked):
        self.at.append(self.read())
        if self.advance is not None:
            self.advance(self.cost)
        return SimpleNamespace(q=np.array(q, dtype=float), status=self.status)


def test_the_default_clock_is_the_real_one():
    eng = Engine(FlatKin(), TimedSolver(time.monotonic))
    assert eng.clock is RealClock
    assert RealClock.now is time.monotonic and RealClock.perf is time.perf_counter


def test_a_callable_clock_times_the_steps_and_decides_idle():
    """A step that moves the clock 3 ms is timed 3 ms (tick and step); the engine is idle once
    no step ran for more than IDLE_AFTER_S of that clock, not before."""
    now = [500.0]

    def advance(dt):
        now[0] += dt

    solver = TimedSolver(lambda: now[0], advance, cost=0.003, status="converged")
    eng = Engine(FlatKin(), solver, clock=lambda: now[0])
    s = Sensor(1)
    eng.attach(3, s)
    s.push(Reading(delta=np.array([0.01, 0, 0, 0, 0, 0])))
    eng.tick()
    st = eng.stats
    assert st.solve_count == 1 and st.solve_median_us == pytest.approx(3000.0, abs=1e-6)
    assert st.step_median_us == pytest.approx(3000.0, abs=1e-6)  # the clock moved only in the step
    assert not st.idle
    advance(IDLE_AFTER_S)
    assert not eng.stats.idle  # exactly IDLE_AFTER_S since the step ended
    advance(0.001)
    assert eng.stats.idle


def test_a_clock_that_is_neither_callable_nor_has_now_is_refused():
    with pytest.raises(TypeError, match="clock must be a callable or have now"):
        Engine(FlatKin(), TimedSolver(time.monotonic), clock=3.0)


def test_the_thread_ticks_at_its_rate_on_the_fake_clock():
    """200 Hz for 1 s of the fake clock: the tick at start and one every 5 ms, at those instants."""
    clock = FakeClock()
    solver = TimedSolver(clock.now)
    eng = Engine(FlatKin(), solver, rate=200, clock=clock)
    t0 = clock.t
    eng.start()
    try:
        clock.await_sleepers(1)
        clock.advance(1.0 + 0.0025)  # half a period past the 200th deadline
        at = np.array(solver.at)
        st = eng.stats
    finally:
        eng.stop()
    assert len(at) == 201
    np.testing.assert_allclose(at - t0, np.arange(201) * 0.005, atol=1e-9)
    assert st.rate_hz == pytest.approx(200.0, rel=1e-9) and st.missed == 0


def test_a_wake_ticks_at_once_and_the_schedule_goes_on_from_that_tick():
    """At 10 Hz: a wake 30 ms after the first tick ticks then (not at 100 ms), and the next ticks
    follow a period after it (130 ms, 230 ms)."""
    clock = FakeClock()
    solver = TimedSolver(clock.now)
    eng = Engine(FlatKin(), solver, rate=10, clock=clock)
    t0 = clock.t
    eng.start()
    try:
        clock.await_sleepers(1)
        clock.advance(0.03)
        assert len(solver.at) == 1
        eng.wake()
        clock.advance(0.0)  # the woken thread ticks and waits again
        assert len(solver.at) == 2
        clock.advance(0.21)
        at = np.array(solver.at)
    finally:
        eng.stop()
    np.testing.assert_allclose(at - t0, [0.0, 0.03, 0.13, 0.23], atol=1e-9)
