"""Kinematics: Kleinfinger transforms, tree FK and Jacobians, constraints, SVD solver. No viser here.

    from cinegen_app.kinematics import Kinematics, KinematicsError, Solver, SolverOptions, Target
    Solver(kin, limits=[...])   # inequalities kept on every step (`limits.Limit`; collision/limit.py)

The numba kernels (kernels/) are compiled or loaded before the first drag by
`cinegen_app.engine.prepare` (with the collision kernels).
"""

from .analysis import TaskAnalysis, analyse, analyse_task, mobility
from .constraints import LoopClosure, LockedJoint, Target, TargetTask
from .limits import Limit
from .solver import SolveResult, Solver, SolverOptions
from .tree import Kinematics, KinematicsError

__all__ = ["Kinematics", "KinematicsError", "Solver", "SolverOptions", "SolveResult", "Target", "Limit",
           "LoopClosure", "TargetTask", "LockedJoint", "TaskAnalysis", "analyse", "analyse_task",
           "mobility"]

