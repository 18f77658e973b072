"""Kinematics: Kleinfinger transforms, tree FK and Jacobians, constraints, SVD solver. No viser here.

    from cinegen_app.kinematics import Kinematics, KinematicsError, Solver, SolverOptions, Target
    prepare(progress)   # compile / load the numba kernels (kernels/) before the first drag
"""

from .analysis import TaskAnalysis, analyse, analyse_task, mobility
from .constraints import LoopClosure, LockedJoint, Target, TargetTask
from .solver import SolveResult, Solver, SolverOptions
from .tree import Kinematics, KinematicsError

__all__ = ["Kinematics", "KinematicsError", "Solver", "SolverOptions", "SolveResult", "Target",
           "LoopClosure", "TargetTask", "LockedJoint", "TaskAnalysis", "analyse", "analyse_task",
           "mobility", "prepare", "warmup"]


def prepare(progress=None) -> float:
    """Compile (or load from the disk cache) every kernel the app uses, by running each on a tiny
    robot with a loop, a mimic joint and pose / position targets. `progress(done, total, label)` is
    called before each phase and once at the end (done == total). Returns the seconds spent."""
    from .prepare import prepare as _prepare
    return _prepare(progress)


def warmup() -> None:
    """`prepare()` without progress reports."""
    prepare()
