"""The compiled hot path (numba): layout, forward kinematics, constraint rows, linear algebra, step drivers.

Plain loops over flat arrays bundled in `RobotArrays` / `LoopArrays` / `TargetArrays` /
`Workspace` (layout.py); every kernel also runs as plain Python (`kernel.py_func`).
"""

from .bind import bind, call_bound
from .plain import run
from .fk import fk, node_jacobian, sync_mimic
from .layout import (CACHE_DIR, HAVE_NUMBA, LoopArrays, RobotArrays, TargetArrays, Workspace,
                     make_workspace)
from .lean import damped_normal_solve, lean_solve
from .linalg import loop_block, priority_solve, priority_solve_levels, singular_values, small_svd
from .rows import evaluate, loop_rows, sanitize_targets, target_rows
from .step import step_kernel
from .task import projected_task_jacobian

__all__ = ["bind", "call_bound", "run", "RobotArrays", "LoopArrays", "TargetArrays", "Workspace", "make_workspace", "fk",
           "node_jacobian", "sync_mimic", "loop_rows", "target_rows", "evaluate", "sanitize_targets",
           "small_svd", "singular_values", "damped_normal_solve", "lean_solve", "loop_block", "priority_solve",
           "priority_solve_levels", "step_kernel", "projected_task_jacobian", "CACHE_DIR", "HAVE_NUMBA"]
