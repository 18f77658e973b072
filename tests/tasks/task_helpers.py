"""Shared by the task tests: the library robots and the pick-and-place task on robots/panda-table.raff."""

from __future__ import annotations

import copy
from pathlib import Path

from cinegen_app.raff.parser import load_raff
from cinegen_app.tasks import parse_task
from cinegen_app.tasks.robot import TaskRobot

REPO = Path(__file__).resolve().parents[2]
ROBOTS = REPO / "robots"
PICK = ROBOTS / "tasks" / "panda-pick.task.json"
DOWN = {"link": "9", "xyz": [450, 100, 341], "rpy": [180, 0, 0]}

#: five waypoints: a blend (into a line), a line, a grasp
FIVE = {"format": "cinegen-task/1", "robot": "panda", "speed": 0.5,
        "objects": {"box1": {"box": [40, 40, 40], "xyz": [450, 100, 321]}},
        "waypoints": [
            {"name": "start", "joints": {"joint1": 0, "joint2": -45, "joint3": 0, "joint4": -135,
                                         "joint5": 0, "joint6": 90, "joint7": 45}},
            {"name": "above", "move": "joint", "pose": {"link": "9", "xyz": [450, 100, 440], "rpy": [180, 0, 0]},
             "blend": 30},
            {"name": "down", "move": "line", "pose": DOWN},
            {"name": "grab", "action": "grasp", "object": "box1"},
            {"name": "away", "move": "joint", "joints": {"joint1": -30, "joint2": -30, "joint4": -120}}]}


def robot(name: str = "panda-table") -> TaskRobot:
    doc = load_raff(ROBOTS / f"{name}.raff")
    return TaskRobot(next(iter(doc.robots.values())))


def task(data=None, **changes):
    d = copy.deepcopy(FIVE if data is None else data)
    d.update(changes)
    return parse_task(d, "test.task.json")
