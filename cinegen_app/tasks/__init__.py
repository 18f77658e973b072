"""Tasks: waypoints (the `cinegen-task/1` file), trajectories, the simulation check, execution.

    from cinegen_app.tasks import load_task, plan_task, check_plan, TaskRunner
"""

from .format import FORMAT, Pose, Task, TaskError, Waypoint, dump_task, load_task, parse_task, save_task

__all__ = ["FORMAT", "Pose", "Task", "TaskError", "Waypoint", "dump_task", "load_task", "parse_task", "save_task"]
