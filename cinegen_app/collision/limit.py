"""Collision avoidance as a limit of the solver: `CollisionLimit` holds a robot's collision model and options.

    solver = solver_for(kin)                      # Solver(kin, limits=[CollisionLimit(kin)])
    collision_model(solver).set_obstacles(obs)    # the model, built on first use
    solver.options.collision_margin_m = 0.02      # the limit's options, set by name on the solver
    res = solver.step(q, targets)                 # avoid=None: on for shapes / obstacles
    res.collision.distance                        # the `CollisionReport` (None when not applied)

The solver (`kinematics.limits.Limit`) runs its plain step, then `CollisionLimit.project`: the
model's avoiding step (`avoid.CollisionModel.avoid`: rows, projection, second-order check, loops
re-closed). `admits` refuses a seed closer than the margin (the restarts of an avoiding solve).
Whoever builds the solver for a robot of the app (engine, engine process, tasks) composes the
limit with `solver_for`; a solver built without it (`collision_limit(solver)` adds it) never
avoids collisions.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, replace

import numpy as np

from ..kinematics.solver import Solver
from .avoid import CollisionModel, CollisionReport, wants_avoidance
from .rows import check_parameters

__all__ = ["CollisionLimit", "CollisionOptions", "solver_for", "collision_limit", "collision_model"]


@dataclass
class CollisionOptions:
    """The collision limit's options, with their unit (read and set through `solver.options`)."""

    avoid_collisions: bool = True  # avoid=None: on when the robot declares shapes or has obstacles
    collision_margin_m: float = 0.01  # m: safety margin d_s no pair may come closer than
    collision_influence_m: float = 0.05  # m: influence distance d_i where the damper starts
    collision_xi_m: float = 0.02  # m per step: largest approach per step at d_i (<= d_i - d_s)
    collision_cutoff_m: float = 0.1  # m: rows for pairs closer than this (>= d_i; farther culled)

    def __setattr__(self, name, value):
        object.__setattr__(self, name, value)
        object.__setattr__(self, "_version", self.__dict__.get("_version", 0) + 1)


class CollisionLimit:
    """No checked pair of collision shapes, or shape and obstacle, comes closer than
    `collision_margin_m` (a `kinematics.limits.Limit`; see the module)."""

    name = "collision"

    def __init__(self, kin, options: CollisionOptions | None = None, **overrides):
        self.kin = kin
        self.options = replace(options or CollisionOptions(), **overrides)
        self._model: CollisionModel | None = None
        self._lock = threading.Lock()
        self._wants: bool | None = None  # avoid=None before a model exists (`wants_avoidance`)
        self._key: tuple | None = None  # (options, their version, row key)

    @property
    def model(self) -> CollisionModel:
        """The robot's collision model (shapes, allowed-collision matrix, obstacles), built once on
        first use; `set_obstacles` on it adds document / GUI ones."""
        if self._model is None:
            with self._lock:  # one build when several threads ask at once
                if self._model is None:
                    self._model = CollisionModel(self.kin)
        return self._model

    @property
    def built(self) -> bool:
        """Whether the model exists already (`model` builds it)."""
        return self._model is not None

    def active(self, solver) -> bool:
        """On by default when `avoid_collisions` and the robot declares shapes or has obstacles
        (its own or given to the model); no model is built for a robot without either."""
        if not self.options.avoid_collisions:
            return False
        if self._model is None:
            if self._wants is None:  # once: no model is built for nothing
                self._wants = wants_avoidance(self.kin)
            if not self._wants:
                return False
        return self.model.active_by_default

    def key(self) -> tuple[float, float, float, float]:
        """(d_influence, d_safety, xi, cutoff) of the rows, checked once per options change."""
        o = self.options
        version = o._version  # (set by the dataclass's __init__ already)
        cached = self._key
        if cached is not None and cached[0] is o and cached[1] == version:
            return cached[2]
        key = (float(o.collision_influence_m), float(o.collision_margin_m), float(o.collision_xi_m),
               max(float(o.collision_cutoff_m), float(o.collision_influence_m)))
        check_parameters(key[0], key[1], key[2])
        self._key = (o, version, key)
        return key

    def project(self, solver, q0: np.ndarray, free: np.ndarray, locked, q_step: np.ndarray
                ) -> tuple[np.ndarray, CollisionReport, bool]:
        # (every step of a drag comes here: the model and the key without a call when they exist)
        model = self._model if self._model is not None else self.model
        o, cached = self.options, self._key
        key = cached[2] if cached is not None and cached[0] is o and cached[1] == o._version else self.key()
        q_new, report = model.avoid(solver, q0, free, locked, q_step, key, int(solver.options.max_halvings))
        return q_new, report, report.changed

    def admits(self, solver, q: np.ndarray) -> bool:
        """No checked pair closer than the margin at q."""
        rows = self.model.rows_at(q, *self.key())
        return not (rows.dist.size and float(rows.dist.min()) < self.options.collision_margin_m)


def solver_for(kin, options=None, **overrides) -> Solver:
    """The solver of a robot of the app: `Solver(kin, options, limits=[CollisionLimit(kin)])`;
    overrides name solver or collision options."""
    return Solver(kin, options, limits=[CollisionLimit(kin)], **overrides)


def collision_limit(solver) -> CollisionLimit:
    """The solver's `CollisionLimit`, added to it when it has none."""
    limit = solver.limit(CollisionLimit.name)
    if limit is None:
        limit = solver.add_limit(CollisionLimit(solver.kin))
    return limit


def collision_model(solver) -> CollisionModel:
    """The solver's collision model (`collision_limit(solver).model`)."""
    return collision_limit(solver).model
