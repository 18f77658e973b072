"""Limits: inequalities a `Solver` keeps on the steps it takes, given to it from outside.

    solver = Solver(kin, limits=[limit])           # or solver.add_limit(limit) later
    res = solver.step(q, targets)                  # avoid=None: the limits active by default
    res = solver.step(q, targets, avoid=True)      # every limit; avoid=False: the plain step
    res.reports[limit.name]                        # the limit's report on the step (also res.<name>)
    solver.options.<a limit option> = value        # a limit's options, read and set by name

As in mink (`solve_ik(configuration, tasks, limits, dt)`, each `Limit` giving `G dq <= h`), the
solver knows no particular limit: collision avoidance is one (`collision.limit.CollisionLimit`,
which holds the collision model and its options). A limit's part of a step:

- `project(solver, q0, free, locked, q_step)`: the solver's plain step (loops, locks, joint
  limits, targets, null space) proposes q0 -> q_step; the limit returns the q it allows instead
  (q0 within the joint limits), its report and whether it changed the step. Several limits
  project in the order given, each the step left by the previous ones (a later limit may undo
  an earlier one's correction: give the most important last). A projection keeps the joint
  limits and, with loops, the loops closed (`solver.solve(q, {}, locked, avoid=False)` closes
  them). free: 1.0 / 0.0 per joint (locked and mimic joints 0).
- `admits(solver, q)`: whether q satisfies the limit (a restart's random seed must, else it
  is drawn again).
- `active(solver)`: whether the limit applies by default (`avoid=None`) to this robot now.
- `options`: None or a dataclass of the limit's own options; its field names are read and set
  through `solver.options` as the solver's own are (the GUI, the engine process forward an
  option by name), so they must not repeat a `SolverOptions` field or another limit's option.
- `name`: the key of its report in `SolveResult.reports`, unique among the solver's limits.

With no limit the solver is exactly the plain one.
"""

from __future__ import annotations

from dataclasses import fields, is_dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np

__all__ = ["Limit", "option_names"]


@runtime_checkable
class Limit(Protocol):
    """An inequality the solver keeps on its steps (see the module)."""

    name: str
    options: Any

    def active(self, solver) -> bool:
        """Applies by default (`avoid=None`)."""
        ...

    def project(self, solver, q0: np.ndarray, free: np.ndarray, locked, q_step: np.ndarray
                ) -> tuple[np.ndarray, Any, bool]:
        """(the q allowed instead of q_step, the report, whether the step changed)."""
        ...

    def admits(self, solver, q: np.ndarray) -> bool:
        """q satisfies the limit."""
        ...


def option_names(options) -> tuple[str, ...]:
    """The option names a limit's options object gives (its dataclass fields; none for None)."""
    if options is None:
        return ()
    if not is_dataclass(options):
        raise TypeError(f"a limit's options must be a dataclass or None, not {type(options).__name__}")
    return tuple(f.name for f in fields(options) if not f.name.startswith("_"))
