"""The solver before and after its kernels are compiled (`kernels.plain`): the same steps, and a
switch half-way through a drag that keeps the pose and every constraint.

Truths: the compiled kernels (numba) on the same inputs; the loop closure measured by the numpy
reference forward kinematics (`Kinematics.forward_reference`, no kernel)."""

from __future__ import annotations

import importlib
import threading

import numpy as np
import pytest

import kinfixtures as fx
from cinegen_app.kinematics import Kinematics, Solver
from cinegen_app.kinematics.kernels import plain

prepare_module = importlib.import_module("cinegen_app.engine.prepare")  # the module, not the function


@pytest.fixture
def deferred():
    """The kernel groups deferred (plain Python, even where compiled) for the test; compiled
    again afterwards."""
    plain.defer(early=False)
    try:
        yield
    finally:
        for group in plain.GROUPS:
            plain.mark_ready(group)


def drag_targets(kin, q, node, steps, reach=0.04):
    """A drag: the node's position moved along a straight line, one target per tick."""
    start = kin.forward(q)[node][:3, 3].copy()
    return [start + np.array([reach, -0.5 * reach, 0.3 * reach]) * (k + 1) / steps for k in range(steps)]


def all_ready():
    """Every kernel group compiled: the step's ("solver") and the kinematics' ("core") too."""
    for group in plain.GROUPS:
        plain.mark_ready(group)


def run_drag(kin, targets, node, switch_at=None):
    """q after each tick; `switch_at`: the kernels become ready before that tick."""
    solver = Solver(kin)
    q = kin.home()
    out, compiled = [], []
    for k, t in enumerate(targets):
        if switch_at is not None and k == switch_at:
            all_ready()
        compiled.append(solver.compiled)
        q = solver.step(q, {node: t}).q
        out.append(q.copy())
    return out, compiled


def robots():
    delta, _ = fx.delta()
    return [("panda", Kinematics(fx.panda())), ("delta", Kinematics(delta)),
            ("gripper", Kinematics(fx.gripper(-1.0, 0.01, (-0.02, 0.05))))]


@pytest.mark.parametrize("name,kin", robots(), ids=[r[0] for r in robots()])
def test_plain_steps_equal_compiled_steps(name, kin, deferred):
    node = kin.nodes[-1]
    targets = drag_targets(kin, kin.home(), node, 12)
    plain_run, flags = run_drag(kin, targets, node)
    assert not any(flags)  # every step of this run was plain Python
    all_ready()
    compiled_run, flags = run_drag(kin, targets, node)
    assert all(flags)
    for a, b in zip(plain_run, compiled_run):
        np.testing.assert_allclose(a, b, atol=1e-9)
    assert not np.allclose(plain_run[-1], kin.home())  # the drag moved the robot


def test_the_switch_mid_drag_keeps_the_pose_and_the_loops(deferred):
    """A Delta dragged for 20 ticks, the kernels ready from tick 8: every q equals the one of an
    all-compiled drag, no tick moves more than a step's bound, the loops stay closed."""
    robot, _ = fx.delta()
    kin = Kinematics(robot)
    node = kin.nodes[-1]
    targets = drag_targets(kin, kin.home(), node, 20)
    switched, flags = run_drag(kin, targets, node, switch_at=8)
    assert flags[:8] == [False] * 8 and all(flags[8:])
    reference, _ = run_drag(kin, targets, node)
    bound = Solver(kin).options
    previous = kin.home()
    for a, b in zip(switched, reference):
        np.testing.assert_allclose(a, b, atol=1e-9)
        step = np.abs(a - previous)
        limit = np.where(kin.arrays.revolute, bound.max_step_rad, bound.max_step_m)
        assert np.all(step <= limit + 1e-12)
        previous = a
    poses = kin.forward_reference(switched[-1])
    for loop in kin.loops:
        gap = poses[loop.a][:3, 3] - poses[loop.b][:3, 3]
        assert np.linalg.norm(gap) < 1e-6


def test_a_taken_phase_is_prepared_after_the_others():
    """Another process compiling a phase (its lock held here) does not hold this one up: the
    free phase runs first, the taken one once the lock is released."""
    from cinegen_app.kinematics.kernels import CACHE_DIR
    if CACHE_DIR is None:
        pytest.fail("the kernels have no cache directory here: the phase locks are not used")
    seen: list[str] = []
    ready = threading.Event()
    with prepare_module._phase_lock("forward", blocking=True):
        thread = threading.Thread(target=lambda: (prepare_module.prepare(
            lambda done, total, label: seen.append(label), phases=("forward", "analysis")), ready.set()))
        thread.start()
        while "Jacobians and task analysis" not in seen or seen.count("forward kinematics") < 2:
            assert thread.is_alive()
            threading.Event().wait(0.01)
        assert not ready.is_set()  # still waiting for the forward phase's lock
    thread.join(60)
    assert ready.is_set()
    labels = [s for s in seen if s != "ready"]
    assert labels == ["forward kinematics", "Jacobians and task analysis", "forward kinematics"]


def test_the_step_waits_for_the_rows_and_solve_it_calls():
    """The step compiles the constraint rows and the task-priority solve into it (NEEDS): with the
    task-priority solve taken by another process (its lock held here) the free rows run, the
    step waits for the solve instead of compiling its kernels a second time."""
    from cinegen_app.kinematics.kernels import CACHE_DIR
    if CACHE_DIR is None:
        pytest.fail("the kernels have no cache directory here: the phase locks are not used")
    order: list[str] = []
    shown: list[str] = []
    with prepare_module._phase_lock("linalg", blocking=True):
        thread = threading.Thread(target=lambda: prepare_module.prepare(
            lambda done, total, label: shown.append(label), phases=("step", "linalg", "rows"), finished=order.append))
        thread.start()
        # the rows done, waiting for the task-priority solve
        while order != ["rows"] or shown[-1] != "task-priority solve":
            assert thread.is_alive() and "step" not in order
            threading.Event().wait(0.01)
        assert "step" not in order
    thread.join(120)
    assert order == ["rows", "linalg", "step"]
    assert prepare_module.start_helper(("linalg",)) is None  # cached now: no helper process


def test_a_compiled_step_is_taken_before_its_group_is_ready(monkeypatch):
    """`defer(early=True)` (as `cinegen serve` does): the step kernel, compiled in this process,
    runs compiled although the group is still deferred; the results are the compiled ones."""
    robot, _ = fx.delta()
    kin = Kinematics(robot)
    node = kin.nodes[-1]
    targets = drag_targets(kin, kin.home(), node, 6)
    reference, _ = run_drag(kin, targets, node)  # everything ready: compiled
    plain.defer(early=True)
    monkeypatch.setattr(plain, "plain", lambda kernel: pytest.fail(f"{kernel} ran as plain Python"))
    try:
        assert not plain.is_ready("core")
        early, flags = run_drag(kin, targets, node)
    finally:
        for group in plain.GROUPS:
            plain.mark_ready(group)
    assert all(flags)
    for a, b in zip(early, reference):
        np.testing.assert_allclose(a, b, atol=0)
