"""The engine makes every target that is not being dragged a pin (priority level 0, held first).

Truths: the Panda's forward kinematics before / after (the hand held within 1 mm while its
elbow is dragged), and the targets the engine hands to a recording solver (which node gets
which level, where a released target is pinned).
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from cinegen_app.engine import core as engine_mod
from cinegen_app.engine import Engine
from cinegen_app.kinematics import Kinematics
from cinegen_app.kinematics.constraints import Target
from cinegen_app.sensors.base import Reading, Sensor
from fake_clock import FakeClock
from kinfixtures import library_robots

ELBOW = 4  # the Panda's link 4 (its frame on the elbow joint)


class RecordingSolver:
    """Keeps q; records the targets of every step."""

    def __init__(self):
        self.calls = []

    def step(self, q, targets, locked):
        self.calls.append(dict(targets))
        return SimpleNamespace(q=np.array(q, dtype=float), status="max_iterations")


@pytest.fixture(scope="module")
def panda():
    return next(Kinematics(r) for key, r in library_robots() if key.endswith(":panda"))


def level(t):
    return t.priority if isinstance(t, Target) else None


def test_dragging_the_elbow_with_the_hand_held_leaves_the_hand(panda):
    """The real solver through the engine: the hand's sensor is still, the elbow's (position only)
    pulls 50 mm sideways: the elbow swings at least 30 mm, the hand stays within 1 mm; pulled
    50 mm along x the hand stays within 1 mm too."""
    for offset, min_move in (([0.0, 0.05, 0.0], 0.03), ([0.05, 0.0, 0.0], 0.0)):
        eng = Engine(panda, rate=500)
        hand = panda.nodes[-1]
        T0 = eng.poses()
        eng.attach(hand, Sensor(1))
        elbow_sensor = Sensor(2, rotation=0)
        eng.attach(ELBOW, elbow_sensor, translation=3, rotation=0)
        goal = T0[ELBOW].copy()
        goal[:3, 3] += offset
        for k in range(1, 401):  # a drag: the goal followed in 20 increments, then held
            if k <= 20:
                g = T0[ELBOW].copy()
                g[:3, 3] += np.asarray(offset) * k / 20
                elbow_sensor.push(Reading(pose=g))
            eng.tick()
        assert eng.dragged_nodes() == {ELBOW}
        T1 = eng.poses()
        assert np.linalg.norm(T1[hand][:3, 3] - T0[hand][:3, 3]) < 1e-3
        assert np.linalg.norm(T1[hand][:3, :3] - T0[hand][:3, :3]) < 1e-3
        assert np.linalg.norm(T1[ELBOW][:3, 3] - T0[ELBOW][:3, 3]) >= min_move


def test_the_dragged_target_gets_the_lower_level_and_a_released_one_becomes_a_pin(panda):
    """One target: plain (no level). Two: the moved one at level 1, the other a pin at level 0;
    when another target is moved and the first one's window is over, the first is pinned where
    its node is (not at its last, possibly unreachable, goal)."""
    solver = RecordingSolver()
    clock = FakeClock()
    eng = Engine(panda, solver, rate=500, clock=clock)
    hand = panda.nodes[-1]
    T0 = eng.poses()
    s_hand, s_elbow = Sensor(1), Sensor(2, rotation=0)
    eng.attach(hand, s_hand)
    eng.tick()
    assert level(solver.calls[-1][hand]) is None  # a single target: unchanged
    eng.attach(ELBOW, s_elbow, translation=3, rotation=0)
    eng.tick()
    assert all(level(t) is None for t in solver.calls[-1].values())  # nothing moved yet: one level
    far = T0[ELBOW].copy()
    far[:3, 3] += [0.3, 0.0, 0.0]
    s_elbow.push(Reading(pose=far))
    eng.tick()
    call = solver.calls[-1]
    assert level(call[ELBOW]) == 1 and level(call[hand]) == 0
    np.testing.assert_allclose(call[ELBOW].pose, far[:3, 3])
    eng.tick()  # released (no reading): still the most recently moved, still level 1
    assert level(solver.calls[-1][ELBOW]) == 1
    clock.advance(engine_mod.DRAG_WINDOW_S + 0.001)  # the elbow's window is over
    moved = T0[hand].copy()
    moved[:3, 3] += [0.0, 0.0, 0.01]
    s_hand.push(Reading(pose=moved))
    eng.tick()
    call = solver.calls[-1]
    assert level(call[hand]) == 1 and level(call[ELBOW]) == 0
    # the elbow (never moved by this solver) is pinned where it is, not 0.3 m away
    np.testing.assert_allclose(call[ELBOW].pose, T0[ELBOW][:3, 3], atol=1e-12)


def test_a_sensor_that_says_it_is_dragging_is_the_dragged_one(panda):
    """A sensor with `dragging` True (the gizmo during its drag phase) is dragged even when its
    pose has not changed for a while."""
    solver = RecordingSolver()
    eng = Engine(panda, solver, rate=500)
    hand = panda.nodes[-1]
    s_hand, s_elbow = Sensor(1), Sensor(2, rotation=0)
    eng.attach(hand, s_hand)
    eng.attach(ELBOW, s_elbow, translation=3, rotation=0)
    s_elbow.dragging = True
    eng.tick()
    call = solver.calls[-1]
    assert level(call[ELBOW]) == 1 and level(call[hand]) == 0
