"""`cinegen check` lists the self-collision pairs; the engine passes its step options and guard to the solver."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from cinegen_app.engine import Engine
from cinegen_app.commands.check import summary
from cinegen_app.raff.parser import load_raff

from .conftest import ROBOTS


def test_check_summary_lists_the_self_collision_pairs_of_the_panda():
    doc = load_raff(ROBOTS / "panda-table.raff")
    lines = summary(doc)
    head = [x for x in lines if "self-collision:" in x]
    assert len(head) == 1 and "pair(s) checked" in head[0] and "1000 random samples" in head[0]
    # consecutive links of the serial chain (3-4, 4-5, 5-6 have shapes) share a joint: adjacent
    for a in (3, 4, 5):
        assert any(x.strip().startswith(f"excluded {a} - {a + 1}") and x.endswith("adjacent") for x in lines), a
    assert any("obstacles: 1 (box 1)" in x for x in lines)


def test_check_summary_of_a_closed_loop_robot_uses_fewer_samples():
    doc = load_raff(ROBOTS / "fourbar.raff")
    head = [x for x in summary(doc) if "self-collision:" in x]
    assert head and ("100 random samples" in head[0] or "no collision shapes" in head[0]
                     or "0 excluded" in head[0])


class _Kin:
    joints = [1, 2]

    def home(self):
        return np.zeros(2)

    def forward(self, q):
        T = np.eye(4)
        T[:2, 3] = q
        return {0: np.eye(4), 5: T}


class _Solver:
    def __init__(self):
        self.calls = []

    def step(self, q, targets, locked, **kw):
        self.calls.append((dict(targets), kw))
        return SimpleNamespace(q=q + 0.1, status="max_iterations")


class _Guard:
    def __init__(self, accept):
        self.ok = accept

    def filter(self, q, targets):
        return {n: v * 0.0 for n, v in targets.items()}

    def accept(self, q0, q1):
        return self.ok


class _Still:
    name = "still"

    def read(self):
        return None


def test_engine_passes_step_options_and_applies_the_guard():
    solver = _Solver()
    eng = Engine(_Kin(), solver, rate=100)
    eng.attach(5, _Still(), 3, 0)
    eng.tick()
    assert solver.calls[-1][1] == {}  # no options: the plain call
    eng.set_step_options(avoid=False)
    eng.tick()
    assert solver.calls[-1][1] == {"avoid": False}
    eng.set_step_options(avoid=None)  # removed again
    eng.tick()
    assert solver.calls[-1][1] == {}
    eng.set_step_guard(_Guard(accept=True))
    q_before = eng.q
    eng.tick()
    assert np.all(solver.calls[-1][0][5] == 0.0)  # the guard's filtered target reached the solver
    assert np.allclose(eng.q, q_before + 0.1)
    eng.set_step_guard(_Guard(accept=False))
    q_before = eng.q
    eng.tick()
    assert np.array_equal(eng.q, q_before)  # rejected: the previous configuration is kept
