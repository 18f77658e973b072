"""Execution through a RobotLink on the in-process sim driver: exact tracking of the planned
trajectory, pause / resume and Stop within the limits (checked on every command sent), export."""

from __future__ import annotations

import csv
import threading

import numpy as np
import pytest

from polling import wait_until
from robot_helpers import check_stream
from task_helpers import FIVE, robot, task

from cinegen_app.robot.drivers.sim import SimDriver
from cinegen_app.robot.link import RobotLink
from cinegen_app.commands.task import write_trajectory
from cinegen_app.tasks.plan import plan_task
from cinegen_app.tasks.run import TaskRunner, braking_distance
from cinegen_app.robot.shaper import braking_speed


class Recording(SimDriver):
    """The sim driver, keeping every command sent."""

    def __init__(self, *a, **k):
        super().__init__(*a, **k)
        self.sent = []
        self.lock = threading.Lock()

    def send(self, stamp, names, position, velocity) -> None:
        with self.lock:
            self.sent.append((stamp, np.array(position), np.array(velocity)))
        super().send(stamp, names, position, velocity)


def test_braking_distance_inverts_the_shapers_braking_speed():
    v = np.array([0.0, 1e-4, 0.01, 0.3, 1.0, 2.5])
    for dt in (0.01, 0.0137):
        assert np.allclose(braking_speed(braking_distance(v, 1.5, dt), 1.5, dt), v, rtol=1e-12, atol=1e-15)


@pytest.fixture()
def rig():
    panda = robot("panda-table")
    q0 = np.radians([FIVE["waypoints"][0]["joints"][n] for n in panda.limits.names])
    driver = Recording(panda.limits, latency=0.02, rate=100.0, initial=q0)
    link = RobotLink(driver, panda.limits, command_rate=100.0)
    link.start()
    wait_until(lambda: link.link == "ok", what="link ok")
    yield panda, driver, link
    link.close()


def test_the_link_follows_the_trajectory_exactly_and_pauses_within_the_limits(rig):
    panda, driver, link = rig
    plan = plan_task(task(), panda, link.initial_q())
    events = []
    runner = TaskRunner(plan, link, on_event=lambda k, d: events.append(k))
    assert link.enable(True)
    runner.start()
    wait_until(lambda: runner.tau > 1.0, timeout=20, what="task time 1 s")
    runner.pause()
    wait_until(lambda: runner.rate == 0.0 and link.shaper.at_rest, timeout=10, what="paused at rest")
    held = runner.tau
    n = len(driver.sent)
    wait_until(lambda: len(driver.sent) > n + 20, what="commands while paused")
    assert runner.tau == held and np.allclose(driver.sent[-1][1], driver.sent[-5][1])
    runner.resume()
    assert runner.run_until_done(timeout=60) == "done"
    with driver.lock:
        sent = list(driver.sent)
    assert check_stream(sent, panda.limits) > 300
    # the commands lie on the planned path: every command equals the trajectory at its task time
    # (time-scaled by the pause only), so the end is exact and the grasp happened
    assert np.allclose(sent[-1][1], plan.trajectory.sample([plan.trajectory.duration])[0][0], atol=1e-9)
    assert "grasp" in events and "task paused" in events and events[-1] == "task done"
    assert runner.exact_ticks > 0.9 * (len(sent) - 60)


def _moving(panda, link):
    """(plan, runner) of the task on the rig's link, enabled and 1.5 s into its trajectory."""
    plan = plan_task(task(), panda, link.initial_q())
    runner = TaskRunner(plan, link)
    link.enable(True)
    runner.start()
    wait_until(lambda: runner.tau > 1.5, timeout=20, what="moving")
    return plan, runner


def test_stop_brakes_within_the_limits_and_ends_the_task(rig):
    panda, driver, link = rig
    plan, runner = _moving(panda, link)
    link.stop()
    assert runner.run_until_done(timeout=10) == "stopped"
    wait_until(lambda: link.shaper.at_rest, what="standstill")
    with driver.lock:
        sent = list(driver.sent)
    check_stream(sent, panda.limits)
    assert not link.enabled and runner.tau < plan.trajectory.duration


def test_export_writes_the_trajectory_at_the_rate(tmp_path):
    panda = robot("panda-table")
    plan = plan_task(task(), panda)
    out = tmp_path / "t.csv"
    write_trajectory(plan, out, 50.0)
    rows = list(csv.reader(out.open()))
    names = panda.limits.names
    assert rows[0] == ["time"] + [f"{n}.position" for n in names] + [f"{n}.velocity" for n in names]
    data = np.array(rows[1:], dtype=float)
    assert np.allclose(np.diff(data[:-1, 0]), 0.02)
    assert data[-1, 0] == pytest.approx(plan.trajectory.duration, abs=1e-6)
    # velocities are the derivative of the positions (central differences)
    pos, vel = data[:, 1:8], data[:, 8:15]
    fd = (pos[2:-1] - pos[:-3]) / 0.04
    assert np.max(np.abs(fd - vel[1:-2])) < 0.02


def test_a_disable_mid_task_freezes_it_and_enable_continues_within_the_limits(rig):
    panda, driver, link = rig
    plan, runner = _moving(panda, link)
    link.enable(False)  # a released deadman: the link brakes off the path and holds
    wait_until(lambda: link.shaper.at_rest, timeout=10, what="braked")
    frozen = runner.tau
    assert runner.poll() == "running" and runner.tau == frozen
    assert link.enable(True)
    assert runner.run_until_done(timeout=60) == "done"
    with driver.lock:
        sent = list(driver.sent)
    check_stream(sent, panda.limits)
    assert np.allclose(sent[-1][1], plan.trajectory.sample([plan.trajectory.duration])[0][0], atol=1e-9)
