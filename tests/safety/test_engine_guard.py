"""The engine's singularity guard on the Puma's wrist: a scripted drag toward q5 = 0 in each mode."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from cinegen_app.engine import Engine
from cinegen_app.engine.remote import ProcessEngine
from cinegen_app.kinematics import Kinematics, Solver
from cinegen_app.raff.parser import load_raff
from cinegen_app.rotations import rotvec_to_matrix
from cinegen_app.safety import MODES, DragVelocity, SingularityGuard, predict_singularity
from cinegen_app.safety.guard import HARD, task_jacobian_base
from cinegen_app.safety.lookahead import sigma_min

ROBOTS = Path(__file__).resolve().parents[2] / "robots"
PERIOD = 0.002


class _Still:
    """A sensor that never produces a reading (the test sets the target itself)."""

    name = "script"

    def read(self):
        return None


def _drag(mode: str | None, ticks: int = 900, process: bool = False):
    robot = load_raff(ROBOTS / "puma560.raff").robots["puma560"]
    kin = Kinematics(robot)
    if process:  # the engine and the guard's filter in an engine process, the guard's updates here
        engine = ProcessEngine(kin, robot, rate=1 / PERIOD)
        try:
            return _drag_with(kin, engine, engine.solver, mode, ticks)
        finally:
            engine.stop()
    solver = Solver(kin)
    return _drag_with(kin, Engine(kin, solver, rate=1 / PERIOD), solver, mode, ticks)


class _WristDrag:
    """The scripted drag: the Puma's hand turned so that q5 -> 0 at 0.5 rad/s from home, the
    guard given a prediction 20 times a second (as the GUI thread does)."""

    def __init__(self, kin, engine, guard):
        self.kin, self.engine, self.guard = kin, engine, guard
        q = kin.home()
        self.xdot = task_jacobian_base(kin, q, 6, 6) @ np.eye(kin.n)[kin.joint_index[5]] * -0.5
        self.T = kin.forward(q)[6].copy()
        self.history = DragVelocity()
        self.jac = lambda x: task_jacobian_base(kin, x, 6, 6)  # noqa: E731

    def advance(self, k: int):
        """The target one tick on; the prediction handed to the guard on every 25th tick (else None)."""
        T, xdot = self.T, self.xdot
        T[:3, 3] += xdot[:3] * PERIOD
        T[:3, :3] = rotvec_to_matrix(xdot[3:] * PERIOD) @ T[:3, :3]
        self.engine.set_target(6, T)
        self.history.add(k * PERIOD, T)
        if k % 25:
            return None
        pred = predict_singularity(self.jac, self.engine.q, self.history.velocity(6), HARD, horizon=1.0, steps=20,
                                   damping=0.05)
        self.guard.update(6, pred, 6)
        return pred


def _drag_with(kin, engine, solver, mode, ticks):
    engine.attach(6, _Still())
    guard = SingularityGuard(kin, solver, mode=mode or MODES[0], period=PERIOD)
    if mode is not None:
        engine.set_step_guard(guard)
    drag = _WristDrag(kin, engine, guard)
    warned = crossed = None
    top = 0.0
    sig = []
    for k in range(ticks):
        t = k * PERIOD
        q0 = engine.q
        pred = drag.advance(k)
        if warned is None and pred is not None and pred.time < 0.5:
            warned = t
        engine.tick()
        q1 = engine.q
        top = max(top, float(np.max(np.abs(q1 - q0))) / PERIOD)
        s = sigma_min(drag.jac(q1))
        sig.append(s)
        if crossed is None and s < HARD:
            crossed = t
    return warned, crossed, top, np.array(sig)


def test_without_the_guard_the_drag_crosses_the_threshold_after_the_warning():
    warned, crossed, _, _ = _drag(None)
    assert warned is not None and crossed is not None
    assert crossed - warned > 0.3  # announced well ahead


def test_the_guard_of_an_engine_process_gives_the_same_drag():
    """Truth: the same drag with the engine in this process (the guard is rebuilt in the engine
    process from its settings, and every `update` made here is copied there before the tick)."""
    here = _drag("stop at the threshold", ticks=750)
    there = _drag("stop at the threshold", ticks=750, process=True)
    assert np.array_equal(here[3], there[3])
    assert here[:3] == there[:3]
    # the guard did act in these ticks (it holds back from about tick 680 on)
    assert np.abs(here[3] - _drag(None, ticks=750)[3]).max() > 1e-3


def test_stop_at_the_threshold_never_crosses_and_joints_stay_bounded():
    warned, crossed, top, sig = _drag("stop at the threshold")
    assert warned is not None
    assert crossed is None and sig.min() > HARD
    assert top < 6.0  # rad/s (the solver alone may move 50 rad/s: 0.1 rad per 2 ms tick)


@pytest.mark.parametrize("mode", ["slow down"])
def test_slow_down_approaches_slower_than_the_plain_drag(mode):
    _, crossed_free, _, sig_free = _drag(None)
    _, crossed, top, sig = _drag(mode)  # (it creeps on through the singularity: no speed bound there)
    k = int(crossed_free / PERIOD)  # when the plain drag crosses, the slowed one is still above
    assert sig[k] > sig_free[k] and sig[k] > HARD


def test_a_target_held_back_is_followed_tick_by_tick_not_left_part_way():
    """A target jump near the singularity ("slow down"): the guard lets a part of the way through
    each tick, and the engine keeps stepping toward the rest. Truth: whenever the engine goes
    idle (a tick that does not step), one more guarded step of the solver from its q would not
    move the robot; before, a step converged on the part let through made the engine idle there
    (a dragged Delta stopped 0.48 mm short of its target until the next input)."""
    robot = load_raff(ROBOTS / "puma560.raff").robots["puma560"]
    kin = Kinematics(robot)
    solver = Solver(kin)
    engine = Engine(kin, solver, rate=1 / PERIOD)
    engine.attach(6, _Still())
    guard = SingularityGuard(kin, solver, mode="slow down", period=PERIOD)
    engine.set_step_guard(guard)
    drag = _WristDrag(kin, engine, guard)
    k = 0
    while guard.factor >= 1.0:  # drag on until the guard slows the approach
        assert k < 2000, "the guard never slowed the drag"
        drag.advance(k)
        engine.tick()
        k += 1
    T, xdot = drag.T, drag.xdot
    # (the wrist's approach is a turn of the hand about its centre) 0.1 rad on at once, toward it
    T[:3, :3] = rotvec_to_matrix(0.1 * xdot[3:] / np.linalg.norm(xdot[3:])) @ T[:3, :3]
    engine.set_target(6, T)
    stepped = idle = 0
    for _ in range(300):
        if engine.tick() is not None:
            stepped += 1
            continue
        idle += 1
        q = engine.q
        ahead = solver.step(q, guard.filter(q, {6: T.copy()})).q
        assert np.abs(ahead - q).max() < 1e-9, "idle while the guarded solver would still move it"
    assert stepped > 1  # followed over several ticks (the guard lets a tick's share through)
