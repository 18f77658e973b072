"""Collision avoidance: shapes, compiled distances, allowed-collision matrix, inequality rows, step projection.

    from cinegen_app.collision import node_shapes, allowed_collision_matrix, pack, evaluate, project_step
    from cinegen_app.collision import solver_for, collision_model, CollisionLimit  # the solver's limit
"""

from ..kinematics.kernels import layout as _layout  # noqa: F401  (numba's cache is set before a kernel here is decorated)
from .acm import CollisionMatrix, allowed_collision_matrix, format_matrix
from .bundle import CollisionArrays, pack
from .projection import project_step
from .rows import RowsResult, collision_rows, evaluate
from .shapes import fit_points, node_shapes

__all__ = ["node_shapes", "fit_points", "CollisionMatrix", "allowed_collision_matrix", "format_matrix",
           "CollisionArrays", "pack", "collision_rows", "evaluate", "RowsResult", "project_step", "warmup",
           "CollisionLimit", "CollisionOptions", "solver_for", "collision_limit", "collision_model"]

_LIMIT = {"CollisionLimit", "CollisionOptions", "solver_for", "collision_limit", "collision_model"}


def __getattr__(name: str):
    """The solver's collision limit (`limit.py`), imported on first use (it loads the avoiding
    step's kernel module and the solver)."""
    if name in _LIMIT:
        from . import limit
        return getattr(limit, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def warmup() -> None:
    """Compile (or load from cache) the collision kernels once, on a two-link arm and obstacles."""
    import numpy as np

    from ..kinematics import Kinematics
    from ..model import CollisionShape, Link, Obstacle, Robot

    robot = Robot(name="warmup", links={1: Link(id=1, pred=0, d=0.1), 2: Link(id=2, pred=1, d=0.1)})
    kin = Kinematics(robot)
    cap = CollisionShape("capsule", (0.0, 0.0, 0.0), (0.1, 0.0, 0.0), 0.01)
    obstacles = [Obstacle(1, "box", (0.1, 0.1, 0.1), (0.3, 0.0, 0.0)), Obstacle(2, "sphere", (0.05,)),
                 Obstacle(3, "capsule", (0.1, 0.02), (0.0, 0.3, 0.0))]
    arrays = pack(kin, {1: [cap], 2: [cap]}, obstacles, [(1, 2)])
    q = kin.q_file
    res = evaluate(kin, arrays, q, 0.05, 0.01, 0.02, np.inf)
    out = np.zeros(kin.n)
    project_step(np.ascontiguousarray(res.A), np.ascontiguousarray(res.b), len(res.b), np.zeros(kin.n),
                 np.zeros((0, kin.n)), 0, np.ones(kin.n), np.full(kin.n, -1.0), np.full(kin.n, 1.0), out)
    # and the avoiding step of a robot without loops or mimic joints, one compiled call
    # (`CollisionModel.avoid`, `kernel.avoid_kernel`): else its first step with avoidance on
    # would compile it, the engine's tick waiting meanwhile
    from .avoid import CollisionModel
    model = CollisionModel(kin, obstacles)
    model.avoid(None, q, np.ones(kin.n), None, q + 0.01, (0.05, 0.01, 0.02, 0.05), 2)
