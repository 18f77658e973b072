"""Kinematics: Kleinfinger transforms, tree FK and Jacobians, constraints, SVD solver. No viser here.

    from cinegen_app.kinematics import Kinematics, KinematicsError, Solver, SolverOptions, Target
    Solver(kin, limits=[...])   # inequalities kept on every step (`limits.Limit`; collision/limit.py)
    prepare(progress)   # compile / load the numba kernels (kernels/) before the first drag
"""

from .analysis import TaskAnalysis, analyse, analyse_task, mobility
from .constraints import LoopClosure, LockedJoint, Target, TargetTask
from .limits import Limit
from .prepare import prepare  # the function (the submodule name would otherwise shadow it)
from .solver import SolveResult, Solver, SolverOptions
from .tree import Kinematics, KinematicsError

__all__ = ["Kinematics", "KinematicsError", "Solver", "SolverOptions", "SolveResult", "Target", "Limit",
           "LoopClosure", "TargetTask", "LockedJoint", "TaskAnalysis", "analyse", "analyse_task",
           "mobility", "prepare", "warmup"]


def warmup() -> None:
    """`prepare()` without progress reports."""
    prepare()
