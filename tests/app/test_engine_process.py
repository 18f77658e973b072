"""`ProcessEngine` (the engine thread in a process of its own) against an `Engine` in this process.

Truths: an `Engine` in the test's own interpreter, fed the same readings, commands and ticks (the
solver is deterministic, so the process must give the same q to the last bit: what is tested is
that every command and reading reaches the other process, in order, and that what comes back
replaces the local copy), the forward kinematics for where the node went, the joint limits of the
robot file, and the operating system for whether the process is alive.
"""

from __future__ import annotations

import os
import signal
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from cinegen_app.collision.limit import collision_model, solver_for
from cinegen_app.engine import Engine
from cinegen_app.engine.remote import ProcessEngine
from cinegen_app.kinematics import Kinematics
from cinegen_app.model import Obstacle
from cinegen_app.raff.parser import load_raff
from cinegen_app.sensors.base import Reading, Sensor

from ..polling import wait_until

ROBOTS = Path(__file__).resolve().parents[2] / "robots"


def _robot(name: str, file: str):
    return load_raff(ROBOTS / file).robots[name]


@pytest.fixture(scope="module")
def delta():
    robot = _robot("minidelta", "minidelta.raff")
    return robot, Kinematics(robot)


@pytest.fixture()
def pair(delta):
    """A ProcessEngine and an in-process Engine of the MiniDelta, each with its sensor on the platform."""
    robot, kin = delta
    node = robot.sensor_constraints[0].node
    remote = ProcessEngine(kin, robot)
    local = Engine(kin, solver_for(kin))
    try:
        remote.warmup()
        local.warmup()
        sensors = (Sensor(1), Sensor(1))
        remote.attach(node, sensors[0], 3, 0)
        local.attach(node, sensors[1], 3, 0)
        yield remote, local, sensors, node
    finally:
        remote.stop()


def _both(pair, reading: Reading | None = None):
    remote, local, (s_remote, s_local), _ = pair
    if reading is not None:
        s_remote.push(reading)
        s_local.push(reading)
    return remote.tick(), local.tick()


def _circle(T0: np.ndarray, k: int, radius: float = 0.01) -> np.ndarray:
    T = T0.copy()
    a = 0.3 * k
    T[:3, 3] += radius * np.array([np.cos(a) - 1.0, np.sin(a), 0.2 * np.sin(2 * a)])
    return T


def test_a_drag_gives_the_same_q_as_an_engine_in_this_process(pair):
    remote, local, _, node = pair
    T0 = remote.poses()[node]
    for k in range(40):
        r, l_ = _both(pair, Reading(pose=_circle(T0, k)))
        assert np.array_equal(remote.q, local.q), k
        assert r.status == l_.status
        assert np.array_equal(remote.target(node), local.target(node))
    goal = _circle(T0, 39)
    for _ in range(30):
        _both(pair)
    reached = Kinematics.forward(remote.kin, remote.q)[node][:3, 3]
    assert np.linalg.norm(reached - goal[:3, 3]) < 1e-6
    assert remote.last_result.loop_error < 1e-9


def test_commands_read_back_at_once_and_reach_the_process(pair, delta):
    remote, local, _, node = pair
    robot, kin = delta
    j = remote.joints[0]
    hi = float(np.asarray(kin.limits, dtype=float)[0, 1])
    for eng in (remote, local):
        eng.set_joint(j, hi + 1.0)  # clamped to the robot file's limit
    assert remote.q[0] == hi  # at once, before the process answered
    _both(pair)
    assert np.array_equal(remote.q, local.q)
    for eng in (remote, local):
        eng.set_lock(j, 0.1)
    for _ in range(10):
        _both(pair, Reading(delta=np.array([0.001, 0.0, 0.0, 0.0, 0.0, 0.0])))
        assert remote.q[0] == 0.1 and np.array_equal(remote.q, local.q)
    assert remote.locks == {j: 0.1}
    for eng in (remote, local):
        eng.reset()  # locks released, home
    assert remote.locks == {} and np.array_equal(remote.q, remote.home)
    _both(pair, Reading(events=("reset",)))
    assert np.array_equal(remote.q, local.q) and np.array_equal(remote.target(node), local.target(node))
    assert remote.detach(node) is pair[2][0] and remote.attachments() == {}
    remote.tick()
    assert remote.stats.errors == 0


def test_a_reading_queued_before_set_q_reaches_neither_engine(pair):
    """A drag's last reading still in the app's sensor when an Undo sets q: the process drops it
    as the local engine does (it would else pull the platform back where the drag left it)."""
    remote, local, (s_remote, s_local), node = pair
    T = remote.poses()[node].copy()
    T[:3, 3] += [0.01, 0.0, 0.0]
    q = remote.q.copy()
    for s in (s_remote, s_local):
        s.push(Reading(pose=T))  # queued: no wake, not forwarded yet
    for eng in (remote, local):
        eng.set_q(q)
    for _ in range(5):
        _both(pair)
    assert np.array_equal(remote.q, local.q) and np.array_equal(remote.target(node), local.target(node))
    np.testing.assert_allclose(remote.q, q, atol=1e-12)  # the loops polished to round-off, no drag
    np.testing.assert_allclose(remote.target(node)[:3, 3], Kinematics.forward(remote.kin, q)[node][:3, 3],
                               atol=1e-12)


def test_listeners_sinks_and_the_step_listener_see_the_process_steps(pair):
    remote, _, (sensor, _), node = pair
    steps, sunk = [], []
    remote.on_step = lambda q, result, atts: steps.append((q, result.status, atts[node].target.copy()))
    remote.add_q_sink(sunk.append)
    changed = threading.Event()
    remote.subscribe(changed)
    T0 = remote.poses()[node]
    for k in range(5):
        sensor.push(Reading(pose=_circle(T0, k + 1)))
        remote.tick()
        assert np.array_equal(steps[-1][0], remote.q)
        assert np.array_equal(steps[-1][2], remote.target(node))
        assert np.array_equal(sunk[-1], remote.q)
    assert len(steps) == 5 and changed.is_set()
    assert steps[-1][2][:3, 3] == pytest.approx(_circle(T0, 5)[:3, 3])


def test_the_thread_runs_in_the_process_and_follows_readings(pair):
    remote, _, (sensor, _), node = pair
    remote.start()
    assert remote.running
    T = remote.poses()[node].copy()
    T[:3, 3] += [0.01, 0.0, 0.0]
    sensor.push(Reading(pose=T))
    remote.wake()
    wait_until(lambda: np.linalg.norm(remote.poses()[node][:3, 3] - T[:3, 3]) < 1e-6, 10.0, "the platform")
    wait_until(lambda: remote.stats.ticks > 100, 10.0, "the process's statistics")
    st = remote.stats
    assert st.running and st.target_rate_hz == 500.0 and st.steps > 0


def test_a_killed_process_is_restarted_with_the_state_and_the_robot_holds(pair):
    remote, _, (sensor, _), node = pair
    j = remote.joints[1]
    remote.set_lock(j, 0.05)
    remote.start()
    T = remote.poses()[node].copy()
    T[:3, 3] += [0.005, 0.0, 0.0]
    sensor.push(Reading(pose=T))
    remote.wake()
    wait_until(lambda: np.linalg.norm(remote.target(node)[:3, 3] - T[:3, 3]) < 1e-12, 10.0, "the target")
    pid = remote.process_id
    os.kill(pid, signal.SIGKILL)
    wait_until(lambda: remote.stats.errors >= 1, 10.0, "the error")
    held = remote.q
    assert "engine process ended" in remote.stats.last_error
    T2 = T.copy()
    T2[:3, 3] += [0.0, 0.005, 0.0]
    sensor.push(Reading(pose=T2))  # sent while no process runs: the robot holds
    remote.wake()
    assert np.array_equal(remote.q, held)
    wait_until(lambda: remote.restarts == 1 and remote.running and remote.process_id != pid, 60.0, "a new process")
    assert remote.locks == {j: 0.05}  # kept
    T3 = T.copy()
    T3[:3, 3] += [0.0, -0.005, 0.0]
    sensor.push(Reading(pose=T3))
    remote.wake()
    # the new process has the reading (its target comes back) and steps toward it, the lock held
    wait_until(lambda: np.array_equal(remote.target(node), T3), 30.0, "the target from the new process")
    wait_until(lambda: not np.array_equal(remote.q, held), 30.0, "a step of the new process")
    assert remote.q[remote.joints.index(j)] == 0.05


def test_stop_ends_the_process_and_start_resumes_with_the_state(pair):
    remote, _, (sensor, _), node = pair
    remote.start()
    pid = remote.process_id
    remote.stop()
    assert not remote.running
    with pytest.raises(ProcessLookupError):
        os.kill(pid, 0)  # gone (reaped by stop)
    assert node in remote.attachments()
    remote.start()
    T = remote.poses()[node].copy()
    T[:3, 3] += [0.0, 0.0, 0.005]
    sensor.push(Reading(pose=T))
    remote.wake()
    wait_until(lambda: np.linalg.norm(remote.poses()[node][:3, 3] - T[:3, 3]) < 1e-6, 60.0, "the platform")
    assert remote.restarts == 0  # a stop and a start is not an accident


def test_a_sensor_that_raises_is_counted_and_the_engine_goes_on(pair):
    remote, _, (sensor, _), node = pair

    class Broken(Sensor):
        def read(self):
            raise OSError("unplugged")

    other = max(n for n in remote.poses() if n != node)
    remote.attach(other, Broken(2, name="broken one"), 3, 0)
    T = remote.poses()[node].copy()
    T[:3, 3] += [0.003, 0.0, 0.0]
    sensor.push(Reading(pose=T))
    remote.tick()
    st = remote.stats
    assert st.errors >= 1 and "broken one" in st.last_error and "unplugged" in st.last_error
    assert np.array_equal(remote.target(node), T)


BOX = Obstacle(10, "box", (0.3, 0.4, 0.3), (0.45, 0.0, 0.15))  # top face at z = 0.30


def test_options_obstacles_and_avoidance_reach_the_process():
    robot = _robot("panda", "panda.raff")
    kin = Kinematics(robot)
    remote = ProcessEngine(kin, robot)
    try:
        local = Engine(kin, solver_for(kin))
        for eng in (remote, local):
            eng.warmup()
            o = eng.solver.options
            o.collision_margin_m, o.collision_influence_m, o.collision_xi_m = 0.01, 0.05, 0.02
            o.max_step_rad = 0.05
            collision_model(eng.solver).set_obstacles([BOX])
            eng.set_step_options(avoid=True)
        sensors = (Sensor(1), Sensor(1))
        for eng, s in zip((remote, local), sensors):
            eng.attach(9, s, 3, 0)
        # the process compiles the collision kernels when first used (plain Python meanwhile, whose
        # rounding may differ): one avoiding step starts that, then both start from the same q
        hold = remote.poses()[9].copy()
        for eng, s in zip((remote, local), sensors):
            s.push(Reading(pose=hold))
            eng.tick()
        wait_until(lambda: remote.stats.compiled, timeout=900.0, what="the process's collision kernels")
        q_start = kin.home()
        for eng in (remote, local):
            eng.set_q(q_start)
        start = remote.poses()[9][:3, 3].copy()
        down = np.array([0.45, 0.0, 0.15])  # inside the box
        for i in range(80):
            T = np.eye(4)
            T[:3, 3] = start + min(1.0, (i + 1) / 40) * (down - start)
            for eng, s in zip((remote, local), sensors):
                s.push(Reading(pose=T))
                eng.tick()
            assert np.array_equal(remote.q, local.q), i
        rep = remote.last_result.collision
        assert rep is not None and rep.obstacle == 10 and rep.distance > 0.01 - 1e-3
        assert remote.stats.errors == 0
    finally:
        remote.stop()


def test_a_step_guard_is_rebuilt_in_the_process_and_follows_its_updates(delta):
    from cinegen_app.safety.guard import SingularityGuard
    robot, kin = delta
    remote = ProcessEngine(kin, robot)
    try:
        remote.warmup()
        guard = SingularityGuard(kin, remote.solver, mode="stop at the threshold", period=remote.period)
        remote.set_step_guard(guard)
        remote.tick()
        assert remote.stats.errors == 0  # built there from its settings
        guard.update(None)
        remote.tick()
        assert remote.stats.errors == 0
        remote.set_step_guard(None)
        remote.tick()
        assert remote.stats.errors == 0
    finally:
        remote.stop()


def test_a_sensor_that_does_not_wake_the_engine_is_polled(pair):
    """A serial device pushes from its reader thread and calls nothing: its readings still reach
    the process (read here every POLL_S), increments added up as the in-process engine does."""
    remote, _, (sensor, _), node = pair
    assert sensor.wakes_engine is False
    remote.start()
    T0 = remote.target(node).copy()
    for _ in range(10):
        sensor.push(Reading(delta=np.array([0.0005, 0.0, 0.0, 0.0, 0.0, 0.0])))  # no wake()
        time.sleep(0.01)
    goal = T0[:3, 3] + [0.005, 0.0, 0.0]
    wait_until(lambda: np.allclose(remote.target(node)[:3, 3], goal, atol=1e-12), 10.0, "the summed increments")
    wait_until(lambda: np.linalg.norm(remote.poses()[node][:3, 3] - goal) < 1e-6, 10.0, "the platform")


def test_every_command_of_the_protocol_has_its_handler_in_the_process():
    """Truth: the protocol module's own lists: each Command the app can send is applied by the
    process (one handler each, none left over), and a forwarded command is an Engine method."""
    from cinegen_app.engine import Engine
    from cinegen_app.engine.host import COMMANDS
    from cinegen_app.engine.protocol import FORWARDED, Command

    assert set(COMMANDS) == set(Command) - {Command.EXIT}  # exit ends the serving loop itself
    assert all(callable(getattr(Engine, c.value, None)) for c in FORWARDED)
    assert all(COMMANDS[c.value] is COMMANDS[c] for c in COMMANDS)  # found by the plain string sent
