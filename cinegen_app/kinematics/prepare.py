"""Compile or load every kernel the app uses before the first drag, reporting progress."""

from __future__ import annotations

import time
from collections.abc import Callable


Progress = Callable[[int, int, str], None]


def _tiny_robot():
    from ..model import Link, LoopConstraint, Mimic, Robot
    links = {1: Link(id=1, pred=0, d=0.1), 2: Link(id=2, pred=1, d=0.1),
             3: Link(id=3, pred=0, joint="prismatic", r=0.1),
             4: Link(id=4, pred=2, d=0.05, limits=(-1.0, 1.0)),
             5: Link(id=5, pred=2, d=0.05, mimic=Mimic(4, -1.0, 0.0))}
    return Robot(name="prepare", links=links, loops=[LoopConstraint(2, 3, "spherical")])


def prepare(progress: Progress | None = None) -> float:
    """Compile (or load from the disk cache) every kernel the app uses, by running each on a tiny
    robot with a loop, a mimic joint and pose / position targets. `progress(done, total, label)` is
    called before each phase and once at the end (done == total). Returns the seconds spent."""
    from .solver import Solver
    from .tree import Kinematics
    t0 = time.perf_counter()
    state: dict = {}

    def build():
        state["kin"] = kin = Kinematics(_tiny_robot())
        state["q"] = kin.clip(kin.q_file)

    def forward():
        state["kin"].forward(state["q"])

    def jacobian():
        from .analysis import task_state
        state["kin"].jacobian(state["q"], 5)
        task_state(state["kin"], state["q"], 5, 3)  # the singularity guard's and look-ahead's

    def step():
        kin, q = state["kin"], state["q"]
        solver = state["solver"] = Solver(kin)
        pose = kin.forward(q)[4]
        solver.step(q, {4: pose[:3, 3].copy()})
        solver.step(q, {4: pose})

    def solve():
        kin, q = state["kin"], state["q"]
        solver = state["solver"]
        solver.solve(q, {4: kin.forward(q)[4][:3, 3] + 0.01}, max_iterations=2)

    phases = [("building a test robot", build), ("forward kinematics", forward),
              ("Jacobians", jacobian), ("solver step", step), ("solver solve", solve)]
    total = len(phases)
    for done, (label, fn) in enumerate(phases):
        if progress is not None:
            progress(done, total, label)
        fn()
    if progress is not None:
        progress(total, total, "ready")
    return time.perf_counter() - t0
