"""Tasks: waypoints (the `cinegen-task/1` file), trajectories, the simulation check, execution.

    from cinegen_app.tasks import load_task, load_task_robot, plan_task, check_plan, TaskRunner

The file format is imported at once; the planner, the check, the runner and the task robot (which
need the kinematics) when first named.
"""

from .format import FORMAT, Pose, Task, TaskError, Waypoint, dump_task, load_task, parse_task, save_task

__all__ = ["FORMAT", "Pose", "Task", "TaskError", "Waypoint", "dump_task", "load_task", "parse_task", "save_task",
           "TaskRobot", "load_task_robot", "plan_task", "check_plan", "TaskRunner"]

_LAZY = {"TaskRobot": "robot", "load_task_robot": "robot", "plan_task": "plan", "check_plan": "check",
         "TaskRunner": "run"}


def __getattr__(name: str):
    """The kinematics-heavy names, imported when first used (PEP 562)."""
    if name in _LAZY:
        from importlib import import_module

        return getattr(import_module(f"{__name__}.{_LAZY[name]}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
