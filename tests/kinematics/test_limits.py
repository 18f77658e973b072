"""Limits given to the solver (`kinematics.limits.Limit`): one written here, unknown to the solver,
is kept on every step; with none the solver is the plain one; kinematics imports no collision."""

from __future__ import annotations

import pickle
from dataclasses import dataclass
from pathlib import Path

import grimp
import numpy as np
import pytest

from cinegen_app.kinematics import Kinematics, Solver
from cinegen_app.kinematics.limits import Limit
from cinegen_app.raff.parser import load_raff

ROBOTS = Path(__file__).resolve().parents[2] / "robots"
HAND = 9  # the Panda's flange


@dataclass
class FloorOptions:
    floor_z_m: float = 0.3
    floor_on: bool = True


class FloorLimit:
    """A workspace inequality: one node's origin stays at or above z = floor_z_m (base frame).
    Its projection: the least change of the step onto the linearised half-space
    J_z dq >= floor + 0.1 mm - z(q0) (free joints), then halved while the node would end below."""

    name = "floor"

    def __init__(self, kin, node: int):
        self.kin, self.node = kin, node
        self.options = FloorOptions()
        self.admitted: list[bool] = []

    def z(self, q) -> float:
        return float(self.kin.forward(q)[self.node][2, 3])

    def active(self, solver) -> bool:
        return self.options.floor_on

    def admits(self, solver, q) -> bool:
        ok = self.z(q) >= self.options.floor_z_m
        self.admitted.append(ok)
        return ok

    def project(self, solver, q0, free, locked, q_step):
        floor = self.options.floor_z_m
        dq = (q_step - q0) * free
        jz = self.kin.jacobian(q0, self.node)[2] * free
        gap = self.z(q0) + jz @ dq - (floor + 1e-4)
        out = dq - jz * (gap / (jz @ jz)) if gap < 0.0 else dq
        for _ in range(30):
            q_new = self.kin.clip(q0 + out)
            if self.z(q_new) >= floor:
                break
            out = 0.5 * out
        else:
            q_new = q0.copy()
        return q_new, {"z": self.z(q_new)}, not np.array_equal(q_new, q_step)


@pytest.fixture(scope="module")
def panda():
    return Kinematics(load_raff(ROBOTS / "panda.raff").robots["panda"])


def _z_truth(kin, q) -> float:
    """The node's height by the numpy reference forward kinematics (not the compiled one the
    limit uses)."""
    return float(kin.forward_reference(q)[HAND][2, 3])


def test_a_limit_written_here_is_kept_on_every_step_and_the_hand_slides_along_it(panda):
    kin = panda
    floor = FloorLimit(kin, HAND)
    assert isinstance(floor, Limit)
    q0 = kin.home()
    start = kin.forward(q0)[HAND][:3, 3]
    floor.options.floor_z_m = start[2] - 0.05
    solver = Solver(kin, limits=[floor])
    plain = Solver(kin)
    goal = start + np.array([0.1, 0.05, -0.2])  # 15 cm below the floor
    q = q_plain = q0
    for i in range(150):
        target = {HAND: start + min(1.0, (i + 1) / 50) * (goal - start)}
        res = solver.step(q, target)
        q = res.q
        assert _z_truth(kin, q) >= floor.options.floor_z_m - 1e-9, i
        assert res.floor is res.reports["floor"] and res.floor["z"] == pytest.approx(_z_truth(kin, q), abs=1e-12)
        assert np.all(q >= kin.limits[:, 0]) and np.all(q <= kin.limits[:, 1])
        q_plain = plain.step(q_plain, target).q
    p = kin.forward_reference(q)[HAND][:3, 3]
    assert p[2] == pytest.approx(floor.options.floor_z_m, abs=1e-3)  # pressed against the floor
    # slid along it toward the goal's x, y (where the projected step vanishes: not the nearest point)
    assert np.linalg.norm(p[:2] - goal[:2]) < 0.5 * np.linalg.norm(start[:2] - goal[:2])
    assert res.status != "converged"  # held off its target
    assert _z_truth(kin, q_plain) < floor.options.floor_z_m - 0.1  # without the limit: through it


def test_options_are_set_by_name_and_avoid_chooses_the_limits(panda):
    kin = panda
    floor = FloorLimit(kin, HAND)
    q = kin.home()
    z0 = kin.forward(q)[HAND][2, 3]
    solver = Solver(kin, limits=[floor], floor_z_m=z0 - 0.005, max_step_rad=0.05)
    assert floor.options.floor_z_m == z0 - 0.005 and solver.options.floor_z_m == z0 - 0.005
    assert solver.options.max_step_rad == 0.05
    below = {HAND: kin.forward(q)[HAND][:3, 3] - [0.0, 0.0, 0.05]}
    assert solver.step(q, below).floor is not None
    solver.options.floor_on = False  # routed to the limit's own options
    assert floor.options.floor_on is False
    off = solver.step(q, below)
    assert off.floor is None and off.reports == {"floor": None}
    assert _z_truth(kin, off.q) < z0 - 0.005  # not kept: one step goes through
    kept = solver.step(q, below, avoid=True)
    assert _z_truth(kin, kept.q) >= z0 - 0.005 and kept.floor is not None
    solver.options.floor_on = True
    assert solver.step(q, below, avoid=False).floor is None
    with pytest.raises(TypeError, match="unknown solver option"):
        Solver(kin, limits=[FloorLimit(kin, HAND)], floor_height=0.1)
    with pytest.raises(ValueError, match="already has a limit"):
        solver.add_limit(FloorLimit(kin, HAND))


def test_limited_solve_stays_above_and_restarts_from_admitted_seeds(panda):
    kin = panda
    floor = FloorLimit(kin, HAND)
    q = kin.home()
    start = kin.forward(q)[HAND][:3, 3]
    floor.options.floor_z_m = start[2] - 0.05
    solver = Solver(kin, limits=[floor])
    below = {HAND: start - [0.0, 0.0, 0.2]}
    assert solver.solve(q, below, avoid=False).converged
    res = solver.solve(q, below, restarts=3, seed=1)
    assert not res.converged and res.restarts == 3
    assert _z_truth(kin, res.q) >= floor.options.floor_z_m - 1e-9
    # every seed was checked, and only admitted ones were descended from
    assert floor.admitted.count(True) == 3
    reachable = {HAND: start + [0.05, 0.0, -0.02]}
    res = solver.solve(q, reachable)
    assert res.converged
    np.testing.assert_allclose(kin.forward_reference(res.q)[HAND][:3, 3], reachable[HAND], atol=2e-6)


def test_without_limits_the_solver_is_the_plain_one(panda):
    kin = panda
    plain = Solver(kin)
    idle = Solver(kin, limits=[FloorLimit(kin, HAND)])
    idle.options.floor_on = False
    q = kin.home()
    start = kin.forward(q)[HAND][:3, 3]
    qa = qb = q
    for i in range(40):
        target = {HAND: start + 0.003 * i * np.array([1.0, -0.5, -1.0])}
        a, b = plain.step(qa, target), idle.step(qb, target)
        assert a.q.tobytes() == b.q.tobytes() and a.status == b.status
        assert a.reports == {} and b.reports == {"floor": None}
        qa, qb = a.q, b.q
    with pytest.raises(AttributeError):
        _ = a.floor  # a solver without that limit has no such report


def test_a_limit_added_later_applies_and_its_report_survives_pickling(panda):
    kin = panda
    solver = Solver(kin)
    q = kin.home()
    z0 = kin.forward(q)[HAND][2, 3]
    floor = solver.add_limit(FloorLimit(kin, HAND))
    floor.options.floor_z_m = z0 - 0.002
    assert solver.limits == (floor,) and solver.limit("floor") is floor and solver.limit("x") is None
    res = solver.step(q, {HAND: kin.forward(q)[HAND][:3, 3] - [0.0, 0.0, 0.05]})
    assert _z_truth(kin, res.q) >= z0 - 0.002
    back = pickle.loads(pickle.dumps(res))  # the engine process sends results to the app
    assert back.floor == res.floor and np.array_equal(back.q, res.q)


def test_kinematics_imports_nothing_of_collision():
    graph = grimp.build_graph("cinegen_app")
    assert not graph.chain_exists(importer="cinegen_app.kinematics", imported="cinegen_app.collision",
                                  as_packages=True)
    kin_modules = [m for m in graph.modules if m.startswith("cinegen_app.kinematics")]
    assert "cinegen_app.kinematics.solver" in kin_modules and "cinegen_app.kinematics.limits" in kin_modules
    for module in kin_modules:
        assert not any(m.startswith("cinegen_app.collision")
                       for m in graph.find_modules_directly_imported_by(module)), module
