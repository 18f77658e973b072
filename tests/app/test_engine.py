"""Engine tests with an injected kinematics (a planar 3R arm in closed form) and simple solvers.

Truths: rigid-transform algebra (scipy's Rotation for the rotation vectors), the closed-form
planar forward kinematics, and the clock for the thread's pacing: a fake clock (tests/fake_clock.py)
that the engine thread runs against, so windows, deadlines and the adaptive rate are driven, not
slept through; the tests of real threads (concurrency, the interpreter's switch interval, a reader
holding no lock) keep the wall clock.
"""

from __future__ import annotations

import contextlib
import threading
import time
from types import SimpleNamespace

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from cinegen_app.engine import Engine, apply_delta
from cinegen_app.engine import core as engine_mod
from cinegen_app.sensors.base import Reading, Sensor
from fake_clock import FakeClock, FakeEvent

L = (0.4, 0.3, 0.2)


def planar_pose(q, upto):
    """Closed form: a planar 3R arm in the xy plane, links along x, node k after joint k."""
    T = np.eye(4)
    ang, x, y = 0.0, 0.0, 0.0
    for k in range(upto):
        ang += q[k]
        x += L[k] * np.cos(ang)
        y += L[k] * np.sin(ang)
    T[:3, :3] = Rotation.from_euler("z", ang).as_matrix()
    T[:3, 3] = (x, y, 0.0)
    return T


class PlanarKin:
    joints = [1, 2, 3]
    limits = np.array([[-3.0, 3.0]] * 3)

    def home(self):
        return np.array([0.1, 0.2, 0.3])

    def forward(self, q):
        return {k: planar_pose(q, k) for k in range(4)}

    def jacobian(self, q, node):
        J = np.zeros((6, 3))
        p = planar_pose(q, node)[:3, 3]
        for k in range(node):
            o = planar_pose(q, k)[:3, 3]
            J[:3, k] = np.cross([0, 0, 1], p - o)
            J[5, k] = 1.0
        return J


class StillSolver:
    """Returns q unchanged (the engine's target bookkeeping is what is tested)."""

    def __init__(self):
        self.calls = []

    def step(self, q, targets, locked):
        self.calls.append((q.copy(), dict(targets), dict(locked)))
        q = np.array(q, dtype=float)
        return SimpleNamespace(q=q, status="converged", loop_error=0.0, target_error=0.0,
                               singular_values=np.ones(3), iterations=1)


class GNSolver:
    """A plain damped Gauss-Newton step on position targets, locks as fixed joints."""

    def __init__(self, kin):
        self.kin = kin

    def step(self, q, targets, locked):
        q = np.array(q, dtype=float)
        for j, v in locked.items():
            q[self.kin.joints.index(j)] = v
        free = [i for i, j in enumerate(self.kin.joints) if j not in locked]
        err_total = 0.0
        for node, t in targets.items():
            t = np.asarray(getattr(t, "pose", t))  # a kinematics Target (priority levels) holds a pose
            p_t = t[:3, 3] if t.shape == (4, 4) else t
            p = self.kin.forward(q)[node][:3, 3]
            e = p_t - p
            err_total += float(np.linalg.norm(e))
            J = self.kin.jacobian(q, node)[:3][:, free]
            dq = J.T @ np.linalg.solve(J @ J.T + 1e-4 * np.eye(3), e)
            q[free] += dq
        return SimpleNamespace(q=q, status="converged" if err_total < 1e-9 else "max_iterations",
                               loop_error=0.0, target_error=err_total, singular_values=np.ones(3),
                               iterations=1)


@contextlib.contextmanager
def running(eng: Engine, clock: FakeClock):
    """The engine thread started and waiting on `clock` (it has joined the simulation); at the
    end the clock runs free (a thread inside a step's `clock.sleep` ends it) and the thread stops."""
    eng.start()
    try:
        clock.await_sleepers(1)
        yield eng
    finally:
        clock.close()
        eng.stop()


def test_attach_initialises_target_at_current_pose_and_detach_frees():
    """Truth: closed-form planar FK at home; detach returns the sensor and clears the target."""
    kin = PlanarKin()
    eng = Engine(kin, StillSolver(), rate=100)
    s = Sensor(1)
    eng.attach(3, s)
    np.testing.assert_allclose(eng.target(3), planar_pose(kin.home(), 3), atol=1e-12)
    assert eng.target(2) is None
    assert eng.detach(3) is s
    assert eng.target(3) is None
    eng.tick()
    assert eng.solver.calls[-1][1] == {}


def test_translation_only_attach_gives_a_position_target():
    """Truth: a sensor with rotation 0 drives 3 equations -> the solver gets the (3,) position."""
    kin = PlanarKin()
    solver = StillSolver()
    eng = Engine(kin, solver, rate=100)
    eng.attach(2, Sensor(1, rotation=0), translation=3, rotation=0)
    eng.tick()
    t = solver.calls[-1][1][2]
    assert np.shape(t) == (3,)
    np.testing.assert_allclose(t, planar_pose(kin.home(), 2)[:3, 3], atol=1e-12)


def _rigid(rv, dp):
    T = np.eye(4)
    T[:3, :3] = Rotation.from_rotvec(rv).as_matrix()
    T[:3, 3] = dp
    return T


@pytest.mark.parametrize("frame", ["world", "link", "camera"])
def test_relative_deltas_move_the_target_by_rigid_algebra(frame):
    """Truth: world: p' = p + dp, R' = Exp(rw) R; link: T' = T · [Exp(rl) | dp];
    camera: world with the increment rotated by base_R_camera (scipy Rotation)."""
    kin = PlanarKin()
    eng = Engine(kin, StillSolver(), rate=100)
    s = Sensor(1)
    eng.attach(3, s)
    T0 = eng.target(3)
    dp = np.array([0.01, -0.02, 0.03])
    rv = np.array([0.1, -0.05, 0.2])
    Rc = Rotation.from_euler("xyz", [0.3, -0.7, 1.1]).as_matrix()
    s.push(Reading(delta=np.concatenate([dp, rv]), frame=frame, camera_R=Rc))
    eng.tick()
    T1 = eng.target(3)
    if frame == "link":
        expected = T0 @ _rigid(rv, dp)
    else:
        if frame == "camera":
            dp, rv = Rc @ dp, Rc @ rv
        expected = np.eye(4)
        expected[:3, :3] = Rotation.from_rotvec(rv).as_matrix() @ T0[:3, :3]
        expected[:3, 3] = T0[:3, 3] + dp
    np.testing.assert_allclose(T1, expected, atol=1e-12)


def test_deltas_accumulate_and_rezero_and_reset_events():
    """Truth: two world increments add; "rezero" puts the target back on the node's FK pose;
    "reset" returns q to home (closed-form FK)."""
    kin = PlanarKin()
    eng = Engine(kin, StillSolver(), rate=100)
    s = Sensor(1)
    eng.attach(3, s)
    T0 = eng.target(3)
    s.push(Reading(delta=np.array([0.01, 0, 0, 0, 0, 0])))
    s.push(Reading(delta=np.array([0.02, 0, 0, 0, 0, 0])))
    eng.tick()
    np.testing.assert_allclose(eng.target(3)[:3, 3] - T0[:3, 3], [0.03, 0, 0], atol=1e-12)
    s.push(Reading(events=("rezero",)))
    eng.tick()
    np.testing.assert_allclose(eng.target(3), planar_pose(eng.q, 3), atol=1e-12)
    eng.set_joint(1, 1.0)
    assert eng.q[0] == pytest.approx(1.0)
    s.push(Reading(events=("reset",)))
    eng.tick()
    np.testing.assert_allclose(eng.q, kin.home())
    np.testing.assert_allclose(eng.target(3), planar_pose(kin.home(), 3), atol=1e-12)


def test_a_rezero_still_queued_leaves_a_passive_target_passive():
    """A jog burst ends with a "rezero" in the gizmo's mailbox; a motor lock then makes the
    targets passive before the engine read it. The rezero snaps the target onto the node (as
    `rezero()` does) and leaves it passive: the mechanism follows the lock alone (closed-form
    planar FK), rather than the target pinning the node where it was and fighting the lock."""
    kin = PlanarKin()
    eng = Engine(kin, GNSolver(kin), rate=100)
    s = Sensor(1)
    eng.attach(3, s, translation=3, rotation=0)
    q0 = eng.q
    s.push(Reading(events=("rezero",)))  # queued, not read yet
    eng.set_passive(None, True)
    eng.set_lock(1, 0.25)
    for _ in range(60):
        eng.tick()
    assert eng.is_passive(3)
    q = eng.q
    assert q[0] == 0.25
    np.testing.assert_allclose(q[1:], q0[1:], atol=1e-12)  # nothing pulled the other joints
    np.testing.assert_allclose(eng.target(3), planar_pose(q, 3), atol=1e-12)  # it follows the node


def _reachable_goal(node=3):
    goal = np.eye(4)
    goal[:3, 3] = planar_pose([0.3, 0.5, -0.2], node)[:3, 3]
    return goal


def test_a_reading_queued_before_set_q_or_reset_is_dropped():
    """Undo right after a release: the drag's last reading, still in the sensor's mailbox, must
    not pull the robot back once q was set (or reset) from outside. Truth: closed-form planar FK
    (the target stays on the node at the q that was set, and q stays there)."""
    kin = PlanarKin()
    for write in ("set_q", "reset"):
        eng = Engine(kin, GNSolver(kin), rate=100)
        s = Sensor(1)
        eng.attach(3, s, translation=3, rotation=0)
        q = np.array([-0.4, 0.2, 0.1]) if write == "set_q" else kin.home()
        s.push(Reading(pose=_reachable_goal()))  # queued, not read yet
        eng.set_q(q) if write == "set_q" else eng.reset()
        for _ in range(20):
            eng.tick()
        np.testing.assert_array_equal(eng.q, q)
        np.testing.assert_allclose(eng.target(3), planar_pose(q, 3), atol=1e-12)
        s.push(Reading(pose=_reachable_goal()))  # a reading after the write is followed
        for _ in range(60):
            eng.tick()
        np.testing.assert_allclose(planar_pose(eng.q, 3)[:3, 3], _reachable_goal()[:3, 3], atol=1e-6)


def test_a_reading_taken_by_the_tick_before_set_q_is_dropped():
    """The tick reads its sensors outside the state lock: q set from outside between that read
    and the reading's use wins too (the sensor below sets q as it is read)."""
    kin = PlanarKin()
    eng = Engine(kin, GNSolver(kin), rate=100)
    q = np.array([-0.4, 0.2, 0.1])

    class WriteOnRead(Sensor):
        def read(self):
            rd = super().read()
            if rd is not None:
                eng.set_q(q)  # another thread's Undo, between the tick's read and its use
            return rd

    s = WriteOnRead(1)
    eng.attach(3, s, translation=3, rotation=0)
    s.push(Reading(pose=_reachable_goal()))
    for _ in range(20):
        eng.tick()
    np.testing.assert_array_equal(eng.q, q)
    np.testing.assert_allclose(eng.target(3), planar_pose(q, 3), atol=1e-12)


def test_absolute_pose_target_is_followed_and_locks_held():
    """Truth: closed-form planar FK reaches a reachable target; the locked joint keeps its
    value exactly while the others move."""
    kin = PlanarKin()
    eng = Engine(kin, GNSolver(kin), rate=100)
    s = Sensor(1)
    eng.attach(3, s, translation=3, rotation=0)
    eng.set_lock(1, 0.25)
    goal = np.eye(4)
    goal[:3, 3] = planar_pose([0.25, 0.6, -0.4], 3)[:3, 3]
    s.push(Reading(pose=goal))
    for _ in range(60):
        eng.tick()
    q = eng.q
    assert q[0] == 0.25
    np.testing.assert_allclose(planar_pose(q, 3)[:3, 3], goal[:3, 3], atol=1e-6)
    np.testing.assert_allclose(eng.poses()[3], planar_pose(q, 3), atol=1e-12)
    eng.release_lock(1)
    assert eng.locks == {}


def test_non_finite_readings_do_not_touch_the_target():
    """Truth: a NaN pose or delta is ignored (target identical to before)."""
    kin = PlanarKin()
    eng = Engine(kin, StillSolver(), rate=100)
    s = Sensor(1)
    eng.attach(3, s)
    T0 = eng.target(3)
    bad = np.eye(4)
    bad[0, 3] = np.nan
    s.push(Reading(pose=bad, delta=np.array([np.inf, 0, 0, 0, 0, 0])))
    eng.tick()
    np.testing.assert_array_equal(eng.target(3), T0)
    with pytest.raises(ValueError):
        eng.set_lock(1, float("nan"))


class FlakySolver(StillSolver):
    """Raises on every third step, returns a moved q otherwise."""

    def step(self, q, targets, locked):
        self.calls.append(None)
        if len(self.calls) % 3 == 0:
            raise RuntimeError("boom")
        return SimpleNamespace(q=np.array(q) + 0.001, status="max_iterations", loop_error=0.0,
                               target_error=0.0, singular_values=np.ones(3), iterations=1)


def test_exception_in_a_step_is_counted_and_the_thread_survives():
    """Truth: the thread is alive after errors; q is the last good q (finite, advanced only by
    the successful steps: 0.001 each); the error is reported in stats."""
    kin = PlanarKin()
    clock = FakeClock()
    eng = Engine(kin, FlakySolver(), rate=200, clock=clock)
    with running(eng, clock):
        clock.advance(0.3)
        assert eng.running
    assert not eng.running
    st = eng.stats
    calls = len(eng.solver.calls)
    assert st.errors == calls // 3 > 0
    assert "boom" in st.last_error
    good = calls - calls // 3
    np.testing.assert_allclose(eng.q, kin.home() + 0.001 * good, atol=1e-9)


class NaNSolver(StillSolver):
    def step(self, q, targets, locked):
        return SimpleNamespace(q=np.full_like(q, np.nan), status="diverged")


def test_non_finite_solver_output_is_rejected():
    """Truth: a solver returning NaN counts as an error and q stays at home."""
    kin = PlanarKin()
    eng = Engine(kin, NaNSolver(), rate=100)
    eng.tick()
    np.testing.assert_array_equal(eng.q, kin.home())
    assert eng.stats.errors == 1


class BusySolver(StillSolver):
    """Always 'not converged' so every tick runs a step."""

    def step(self, q, targets, locked):
        r = super().step(q, targets, locked)
        r.status = "max_iterations"
        return r


def test_concurrent_api_calls_from_many_threads():
    """Truth: with 8 threads attaching/detaching/locking while the engine runs, nothing raises,
    every tick completes and q stays finite."""
    kin = PlanarKin()
    eng = Engine(kin, GNSolver(kin), rate=500)
    eng.start()
    errors = []

    def worker(k):
        try:
            s = Sensor(k)
            for i in range(200):
                node = 1 + (i + k) % 3
                eng.attach(node, s, rotation=0)
                p = np.eye(4)
                p[:3, 3] = [0.5, 0.1 * np.sin(i), 0]
                s.push(Reading(pose=p))
                eng.set_lock(1 + k % 3, 0.1)
                eng.release_lock(1 + k % 3)
                eng.target(node)
                eng.poses()
                eng.detach(node)
        except Exception as exc:  # pragma: no cover - reported below
            errors.append(exc)

    ts = [threading.Thread(target=worker, args=(k,)) for k in range(8)]
    for t in ts:
        t.start()
    for t in ts:
        t.join()
    eng.stop()
    assert not errors
    assert np.all(np.isfinite(eng.q))
    assert eng.stats.errors == 0


def test_apply_delta_rejects_unknown_frame():
    """Truth: only world, link and camera frames exist (sensors/base.py FRAMES)."""
    with pytest.raises(ValueError):
        apply_delta(np.eye(4), np.zeros(6), "tool")


class SlowFirstSolver(StillSolver):
    """The first step takes 50 ms of `clock` (like the first solver call compiling its kernels;
    ticked by hand, so the step itself moves the clock on)."""

    def __init__(self, clock):
        super().__init__()
        self.clock = clock

    def step(self, q, targets, locked):
        if not self.calls:
            self.clock.advance(0.05)
        return super().step(q, targets, locked)


def test_warmup_step_is_left_out_of_the_statistics():
    """Truth: the solver's own call count: after warmup() (one step, taking 50 ms) the
    statistics hold no step (the GUI says "idle"), and the later step is the only one counted."""
    from cinegen_app.scene.panels.formatting import stats_markdown
    kin = PlanarKin()
    clock = FakeClock()
    solver = SlowFirstSolver(clock)
    eng = Engine(kin, solver, rate=100, clock=clock)
    eng.warmup()
    st = eng.stats
    assert len(solver.calls) == 1 and st.steps == 1
    assert st.solve_count == 0 and st.tick_count == 0 and st.missed == 0
    assert st.idle is True
    assert "solver idle" in stats_markdown(st)
    s = Sensor(1)
    eng.attach(2, s)
    eng.tick()  # the attach made the state dirty: one real (fast) step
    st = eng.stats
    assert len(solver.calls) == 2 and st.solve_count == 1
    assert st.idle is False
    assert "over the last 1 steps" in stats_markdown(st)


class StallOnceSolver(BusySolver):
    """Every step runs; the step numbered `stall_at` stalls for 0.2 s of `clock` (a start-up hiccup)."""

    stall_at = None

    def __init__(self, clock):
        super().__init__()
        self.clock = clock

    def step(self, q, targets, locked):
        if self.stall_at is not None and len(self.calls) == self.stall_at:
            self.clock.sleep(0.2)
        return super().step(q, targets, locked)


def test_missed_deadlines_are_not_counted_in_the_first_second():
    """Truth: the clock. A 0.2 s stall in the first 0.3 s after start is a start-up
    hiccup (grace period STARTUP_GRACE_S = 1 s): no missed deadline; the same stall 1.2 s
    after start is counted."""
    from cinegen_app.engine import STARTUP_GRACE_S
    assert STARTUP_GRACE_S == 1.0
    kin = PlanarKin()
    clock = FakeClock()
    solver = StallOnceSolver(clock)
    solver.stall_at = 3
    eng = Engine(kin, solver, rate=200, clock=clock)
    with running(eng, clock):
        clock.advance(0.6)
        assert len(solver.calls) > 5
        assert eng.stats.missed == 0
        clock.advance(0.6)  # now past the grace period
        solver.stall_at = len(solver.calls) + 2
        clock.advance(0.5)
        assert eng.stats.missed >= 1


class RehearsingSolver(StillSolver):
    """Converges at once (so the ticks after a reading have nothing to solve) and counts the
    rehearsals the engine asks for, with the thread that asked."""

    def __init__(self):
        super().__init__()
        self.rehearsed = 0

    def rehearse(self):
        self.rehearsed += 1
        return True


def test_idle_ticks_rehearse_only_while_a_drag_is_live_and_stay_out_of_the_stats():
    """Truth: the clock and the solver's own call counts. After one reading the engine
    steps once, then rehearses on its idle ticks for REHEARSE_WINDOW_S, then stops; the solve
    statistics count the real steps only."""
    from cinegen_app.engine import REHEARSE_WINDOW_S
    from cinegen_app.sensors.gizmo import GizmoSensor
    kin = PlanarKin()
    clock = FakeClock()
    solver = RehearsingSolver()
    eng = Engine(kin, solver, rate=200, clock=clock)
    g = GizmoSensor(1, 3, 0)
    eng.attach(3, g, 3, 0)
    with running(eng, clock):
        clock.advance(0.3)
        assert solver.rehearsed == 0  # no reading yet: nothing is rehearsed
        p = planar_pose(kin.home(), 3)[:3, 3] + (0.0, 0.01, 0.0)
        g.push_pose(p, np.array([1.0, 0.0, 0.0, 0.0]))
        eng.wake()
        clock.advance(REHEARSE_WINDOW_S + 0.25)
        steps = len(solver.calls)
        n = solver.rehearsed
        # ~REHEARSE_WINDOW_S * 200 Hz idle ticks rehearsed
        assert 5 <= n <= REHEARSE_WINDOW_S * 200 + 5
        st = eng.stats
        assert st.rehearsals == n and st.solve_count == steps and st.steps == steps
        assert steps <= 3  # the attach, the reading: rehearsals are not steps
        clock.advance(0.2)
        assert solver.rehearsed == n  # the drag is over: no more rehearsals


def run_for(eng: Engine, clock: FakeClock, seconds: float):
    """Run the engine thread for `seconds` of `clock` after its start-up grace (STARTUP_GRACE_S,
    in which no deadline is counted); its statistics at the end."""
    with running(eng, clock):
        clock.advance(engine_mod.STARTUP_GRACE_S + seconds)
        return eng.stats


class SlowSolver(BusySolver):
    """Every step runs and takes `delay` s of `clock`."""

    delay = 0.0

    def __init__(self, clock):
        super().__init__()
        self.clock = clock

    def step(self, q, targets, locked):
        self.clock.sleep(self.delay)
        return super().step(q, targets, locked)


def test_missed_rate_is_missed_over_counted_ticks():
    """Truth: the clock. A solver that takes two periods on every step misses every
    deadline: the rate (over the last ticks) is 1; the GUI line shows it in percent."""
    from cinegen_app.scene.panels.formatting import stats_markdown
    clock = FakeClock()
    solver = SlowSolver(clock)
    solver.delay = 0.02
    eng = Engine(PlanarKin(), solver, rate=100, clock=clock)
    run_for(eng, clock, 0.5)
    st = eng.stats
    assert st.missed >= 5 and st.missed_rate == pytest.approx(1.0)
    # every tick's own work (20 ms) is over half its period: none of them woke late
    assert st.missed_late_rate == 0.0
    assert "missed deadlines 100.00 % of ticks" in stats_markdown(st)
    assert "0.00 % by short ticks that woke late" in stats_markdown(st)


def test_an_engine_that_cannot_hold_its_rate_lowers_it_and_says_so():
    """Truth: the clock. Steps of 8 ms cannot hold 500 Hz (2 ms): the engine lowers its rate
    to at most 1 / 8 ms = 125 Hz and the GUI line says so; at a slow requested rate (40 Hz) a
    cheap solver holds, an engine started low climbs back to the requested rate. (20 and 30
    rate checks, every ADAPT_EVERY_S.)"""
    from cinegen_app.engine.stats import ADAPT_UP
    from cinegen_app.scene.panels.formatting import stats_markdown
    clock = FakeClock()
    solver = SlowSolver(clock)
    solver.delay = 0.008
    eng = Engine(PlanarKin(), solver, rate=500, clock=clock)
    st = run_for(eng, clock, 20 * engine_mod.ADAPT_EVERY_S)
    # at most one climb step (ADAPT_UP) above what 8 ms steps can hold: the rate settles there
    assert engine_mod.MIN_RATE_HZ <= st.rate_now_hz <= 125.0 * ADAPT_UP
    assert "cannot hold 500 Hz" in stats_markdown(st)
    clock = FakeClock()
    eng = Engine(PlanarKin(), SlowSolver(clock), rate=40, clock=clock)
    eng.rate_now = 10.0
    st = run_for(eng, clock, 30 * engine_mod.ADAPT_EVERY_S)
    assert st.rate_now_hz > 20.0  # climbed back (to 40 Hz unless the machine is very busy)
    assert st.rate_now_hz < 40.0 or "cannot hold" not in stats_markdown(st)


def test_a_change_that_answers_a_reading_is_urgent_and_other_changes_are_not():
    """Truth: the subscription contract: a tick whose new q answers a new sensor reading sets
    the urgent event with the changed one; a tick that keeps converging without a new reading,
    and set_joint, set only the changed one."""
    kin = PlanarKin()
    eng = Engine(kin, GNSolver(kin), rate=100)
    changed, urgent = threading.Event(), threading.Event()
    eng.subscribe(changed, urgent)
    s = Sensor(1)
    eng.attach(3, s, translation=3, rotation=0)
    goal = np.eye(4)
    goal[:3, 3] = planar_pose([0.3, 0.5, -0.2], 3)[:3, 3]
    s.push(Reading(pose=goal))
    eng.tick()
    assert changed.is_set() and urgent.is_set()
    changed.clear()
    urgent.clear()
    eng.tick()  # converging further toward the same target: no new reading
    assert changed.is_set() and not urgent.is_set()
    changed.clear()
    eng.set_joint(2, 0.1)
    assert changed.is_set() and not urgent.is_set()


def test_start_lowers_the_thread_switch_interval_and_never_raises_it():
    """Truth: the interpreter's sys.getswitchinterval: start() brings Python's 5 ms default down
    to SWITCH_INTERVAL_S; an interval already below it is left alone."""
    import sys

    from cinegen_app.engine import core as engine_core

    before = sys.getswitchinterval()
    try:
        sys.setswitchinterval(0.005)
        eng = Engine(PlanarKin(), StillSolver(), rate=100)
        eng.start()
        eng.stop()
        assert sys.getswitchinterval() == pytest.approx(engine_core.SWITCH_INTERVAL_S)
        sys.setswitchinterval(engine_core.SWITCH_INTERVAL_S / 2)
        eng.start()
        eng.stop()
        assert sys.getswitchinterval() == pytest.approx(engine_core.SWITCH_INTERVAL_S / 2)
    finally:
        sys.setswitchinterval(before)


class BlockingKin(PlanarKin):
    """forward() in the thread named "slow reader" waits (up to 5 s) until released."""

    def __init__(self):
        super().__init__()
        self.entered = threading.Event()
        self.release = threading.Event()

    def forward(self, q):
        if threading.current_thread().name == "slow reader":
            self.entered.set()
            self.release.wait(5.0)
        return super().forward(q)


def test_a_reader_computing_poses_does_not_hold_the_state_lock():
    """While one thread is inside poses()' forward kinematics, the others' state calls (set_joint,
    q) go through, and the poses it returns are those of the q it read, not cached for a newer q."""
    kin = BlockingKin()
    eng = Engine(kin, StillSolver())
    q0 = eng.q
    got = {}
    reader = threading.Thread(target=lambda: got.setdefault("poses", eng.poses()), name="slow reader")
    reader.start()
    assert kin.entered.wait(5.0)
    t0 = time.monotonic()
    eng.set_joint(kin.joints[0], 0.3)  # needs the state lock
    q1 = eng.q
    waited = time.monotonic() - t0
    kin.release.set()
    reader.join(5.0)
    assert waited < 2.0  # did not wait for the 5 s reader
    assert q1[0] == pytest.approx(0.3)
    np.testing.assert_allclose(got["poses"][3], planar_pose(q0, len(kin.joints)), atol=1e-12)
    np.testing.assert_allclose(eng.poses()[3], planar_pose(q1, len(kin.joints)), atol=1e-12)


class LateWake(FakeEvent):
    """The engine's wake-up event, waking `late` s of its clock after each timed wait (a busy machine)."""

    late = 0.008

    def wait(self, timeout=None):
        woken = super().wait(timeout)
        if timeout is not None and not woken:
            self._clock.sleep(self.late)
        return woken


def test_misses_of_short_ticks_that_woke_late_do_not_lower_the_rate():
    """Truth: the clock. A cheap tick that wakes 8 ms late at 200 Hz (5 ms) misses its deadline
    whatever the rate: every miss is shown, the rate holds (a lower one would not help); the same
    engine with 8 ms steps at 500 Hz still lowers it (the other test above). At 200 Hz a tick's own
    work would have to take 2.5 ms (ADAPT_SLOW_TICK of the period) to count against the rate,
    which a loaded machine's hiccups do not reach (at 500 Hz, 1 ms, they did). (8 rate checks.)"""
    clock = FakeClock()
    eng = Engine(PlanarKin(), BusySolver(), rate=200, clock=clock)
    eng._wake = LateWake(clock)
    st = run_for(eng, clock, 8 * engine_mod.ADAPT_EVERY_S)
    assert st.missed_rate > 0.2  # the late wakes miss, and are counted
    assert st.rate_now_hz == 200.0
    # and they are told apart from heavy ticks: (nearly) every miss was a short tick that woke late
    assert st.missed_late_rate >= 0.9 * st.missed_rate
    from cinegen_app.scene.panels.formatting import stats_markdown
    assert f"{st.missed_late_rate * 100:.2f} % by short ticks that woke late" in stats_markdown(st)
