"""The engine's contracts: kinematics and solver protocols, the sensor attachment record, the step listener."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Mapping, Protocol, Sequence

import numpy as np

from ..sensors.base import Sensor

#: Where a robot's engine runs: "thread" (in the app's process) or "process" (`remote`).
ENGINE_KINDS = ("thread", "process")


class KinematicsModel(Protocol):
    """What the engine needs of a robot's kinematics (`kinematics.tree.Kinematics` is one).

    An optional `limits` attribute ((n, 2), rad or m, +-inf or NaN where unlimited) clamps
    `set_joint` / `set_q`."""

    joints: Sequence[int]  # joint ids, the order of q

    def home(self) -> np.ndarray: ...

    def forward(self, q: np.ndarray) -> dict[int, np.ndarray]:
        """{node: base_T_node} (4x4)."""
        ...


class StepResult(Protocol):
    """What the engine reads of a solver step (`kinematics.solver.SolveResult` is one);
    `loop_error` and `target_error`, when present, go into the statistics."""

    q: np.ndarray
    status: str  # "converged" ends stepping until an input changes


class StepSolver(Protocol):
    """One bounded solver step toward the targets with some joints held
    (`kinematics.solver.Solver` is one). A target is a 4x4 pose, a (3,) position or a
    `kinematics.constraints.Target` (partial dof, or a priority level when several targets are
    active and one is dragged)."""

    def step(self, q: np.ndarray, targets: Mapping[int, Any], locked: Mapping[int, float]) -> StepResult:
        ...


@dataclass
class Attachment:
    """A sensor driving one node's target."""

    node: int
    sensor: Sensor
    translation: int
    rotation: int
    target: np.ndarray  # (4, 4) base_T_target; only [:3, 3] is used when rotation == 0
    passive: bool = False  # follow the mechanism (target re-snapped after every step)
    moved_at: float = float("-inf")  # monotonic time a reading last moved the target

    @property
    def position_only(self) -> bool:
        return self.rotation == 0


#: Called on the engine thread after each solver step whose q was stored:
#: (q, result, {node: Attachment}) — q and the mapping are the listener's own copies.
StepListener = Callable[[np.ndarray, StepResult, Mapping[int, Attachment]], None]
