"""The task file `*.task.json` (format `cinegen-task/1`): read, validate, write. File units: mm and degrees.

    {"format": "cinegen-task/1", "robot": "panda", "speed": 0.5,
     "waypoints": [{"name": "start", "joints": {"joint1": 0}},
                   {"name": "down", "move": "line", "pose": {"link": "7", "xyz": [450, 100, 250], "rpy": [180, 0, 0]}},
                   {"name": "grab", "action": "grasp", "object": "box1"}, ...]}

Every problem is a `TaskError` naming the file, the waypoint (its number from 1 and name) and the field.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import threading
from dataclasses import dataclass, field
from pathlib import Path

__all__ = ["FORMAT", "MOVES", "ACTIONS", "Pose", "Waypoint", "Task", "TaskError", "parse_task", "load_task",
           "dump_task", "save_task", "task_to_dict"]

FORMAT = "cinegen-task/1"
MOVES = ("joint", "line")
ACTIONS = ("grasp", "release", "wait")
_WAYPOINT_KEYS = {"name", "move", "joints", "pose", "blend", "speed", "action", "object", "s"}


class TaskError(ValueError):
    """A task file or task that cannot be used; the message names where (file, waypoint, field) and what."""


@dataclass
class Pose:
    """A node's pose in the robot's base frame, file units: xyz in mm, rpy in degrees (None: position only)."""

    link: str
    xyz: tuple[float, float, float]
    rpy: tuple[float, float, float] | None = None


@dataclass
class Waypoint:
    name: str
    move: str = "joint"  # how the robot gets into this waypoint: joint | line
    joints: dict[str, float] = field(default_factory=dict)  # deg / mm by joint name
    pose: Pose | None = None
    blend: float = 0.0  # mm: round the corner here instead of stopping
    speed: float | None = None  # fraction of the joint limits for the move into this waypoint
    action: str | None = None  # grasp | release | wait
    object: str | None = None  # grasp / release: the obstacle ("box1", "obstacle 1", "1")
    s: float = 0.0  # wait: seconds

    @property
    def is_action(self) -> bool:
        return self.action is not None


@dataclass
class Task:
    waypoints: list[Waypoint] = field(default_factory=list)
    speed: float = 0.5
    robot: str | None = None
    source: str = "<task>"
    #: objects the task brings into the scene (obstacles that can be grasped), SI:
    #: name -> {"kind": box|sphere|capsule, "size": (...) m, "xyz": m, "rpy": rad}
    objects: dict = field(default_factory=dict)

    def where(self, k: int) -> str:
        """'file: waypoint 3 "down"' for waypoint index k (from 0)."""
        return f"{self.source}: waypoint {k + 1} {self.waypoints[k].name!r}"


def _number(value, where: str, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise TaskError(f"{where}: {what} must be a finite number, not {value!r}")
    return float(value)


def _triple(value, where: str, what: str) -> tuple[float, float, float]:
    if not isinstance(value, (list, tuple)) or len(value) != 3:
        raise TaskError(f"{where}: {what} must be a list of 3 numbers, not {value!r}")
    return tuple(_number(v, where, f"{what}[{i}]") for i, v in enumerate(value))  # type: ignore[return-value]


def _speed(value, where: str) -> float:
    s = _number(value, where, "speed")
    if not 0.0 < s <= 1.0:
        raise TaskError(f"{where}: speed must be in (0, 1] (a fraction of the joint limits), not {s:g}")
    return s


def _waypoint(raw, k: int, source: str) -> Waypoint:
    where = f"{source}: waypoint {k + 1}"
    if not isinstance(raw, dict):
        raise TaskError(f"{where}: expected an object, not {type(raw).__name__}")
    name = raw.get("name", f"waypoint {k + 1}")
    if not isinstance(name, str) or not name.strip():
        raise TaskError(f"{where}: name must be a non-empty string, not {name!r}")
    where = f"{where} {name!r}"
    unknown = sorted(set(raw) - _WAYPOINT_KEYS)
    if unknown:
        raise TaskError(f"{where}: unknown field {unknown[0]!r} (fields: {', '.join(sorted(_WAYPOINT_KEYS))})")
    wp = Waypoint(name=name)
    action = raw.get("action")
    if action is not None:
        if action not in ACTIONS:
            raise TaskError(f"{where}: action must be one of {', '.join(ACTIONS)}, not {action!r}")
        for key in ("joints", "pose", "move", "blend"):
            if key in raw:
                raise TaskError(f"{where}: an action waypoint has no {key!r} (it does not move the robot)")
        wp.action = action
        if action in ("grasp", "release"):
            obj = raw.get("object")
            if action == "grasp" and (not isinstance(obj, (str, int)) or isinstance(obj, bool) or str(obj) == ""):
                raise TaskError(f"{where}: grasp needs 'object': the obstacle to attach (e.g. \"box1\" or 1)")
            wp.object = None if obj is None else str(obj)
        if action == "wait":
            wp.s = _number(raw.get("s"), where, "s (seconds to wait)")
            if wp.s < 0:
                raise TaskError(f"{where}: s must be >= 0, not {wp.s:g}")
        return wp
    if "object" in raw or "s" in raw:
        raise TaskError(f"{where}: 'object' and 's' belong to an action waypoint")
    move = raw.get("move", "joint")
    if move not in MOVES:
        raise TaskError(f"{where}: move must be one of {', '.join(MOVES)}, not {move!r}")
    wp.move = move
    joints = raw.get("joints", {})
    if not isinstance(joints, dict):
        raise TaskError(f"{where}: joints must be an object {{joint name: value}}, not {joints!r}")
    wp.joints = {str(j): _number(v, where, f"joints.{j}") for j, v in joints.items()}
    pose = raw.get("pose")
    if pose is not None:
        if not isinstance(pose, dict):
            raise TaskError(f"{where}: pose must be an object with link, xyz and optional rpy")
        bad = sorted(set(pose) - {"link", "xyz", "rpy"})
        if bad:
            raise TaskError(f"{where}: pose has an unknown field {bad[0]!r} (fields: link, xyz, rpy)")
        link = pose.get("link")
        if isinstance(link, bool) or not isinstance(link, (str, int)) or str(link) == "":
            raise TaskError(f"{where}: pose.link must name a node (name or id), not {link!r}")
        if "xyz" not in pose:
            raise TaskError(f"{where}: pose.xyz is missing (mm in the robot's base frame)")
        rpy = None if pose.get("rpy") is None else _triple(pose["rpy"], where, "pose.rpy")
        wp.pose = Pose(str(link), _triple(pose["xyz"], where, "pose.xyz"), rpy)
    if wp.pose is not None and wp.joints:
        raise TaskError(f"{where}: give joints or pose, not both")
    if wp.pose is None and not wp.joints and k > 0:
        raise TaskError(f"{where}: a moving waypoint needs joints or pose")
    wp.blend = _number(raw.get("blend", 0.0), where, "blend")
    if wp.blend < 0:
        raise TaskError(f"{where}: blend must be >= 0 mm, not {wp.blend:g}")
    if "speed" in raw:
        wp.speed = _speed(raw["speed"], where)
    return wp


_SIZES = {"box": 3, "sphere": 1, "capsule": 2}


def _objects(raw, source: str) -> dict:
    """The task's objects (file units mm / deg) as SI records."""
    if not isinstance(raw, dict):
        raise TaskError(f"{source}: objects must be an object {{name: {{box: [x, y, z], xyz: [...]}}}}")
    out = {}
    for name, spec in raw.items():
        where = f"{source}: object {name!r}"
        if not isinstance(spec, dict):
            raise TaskError(f"{where}: expected {{\"box\": [sx, sy, sz], \"xyz\": [x, y, z], \"rpy\": [r, p, y]}}")
        kinds = [k for k in _SIZES if k in spec]
        if len(kinds) != 1:
            raise TaskError(f"{where}: give exactly one of box, sphere, capsule")
        bad = sorted(set(spec) - {kinds[0], "xyz", "rpy"})
        if bad:
            raise TaskError(f"{where}: unknown field {bad[0]!r} (fields: {kinds[0]}, xyz, rpy)")
        kind = kinds[0]
        size = spec[kind]
        size = [size] if not isinstance(size, (list, tuple)) else list(size)
        if len(size) != _SIZES[kind]:
            raise TaskError(f"{where}: {kind} takes {_SIZES[kind]} number(s) (mm), not {spec[kind]!r}")
        size = [_number(v, where, kind) for v in size]
        if any(v <= 0 for v in size):
            raise TaskError(f"{where}: {kind} sizes must be > 0 mm")
        xyz = _triple(spec.get("xyz", [0, 0, 0]), where, "xyz")
        rpy = _triple(spec.get("rpy", [0, 0, 0]), where, "rpy")
        out[str(name)] = {"kind": kind, "size": tuple(v / 1000.0 for v in size),
                          "xyz": tuple(v / 1000.0 for v in xyz), "rpy": tuple(math.radians(v) for v in rpy)}
    return out


def parse_task(data, source: str = "<task>") -> Task:
    """A Task from the decoded JSON `data`; TaskError on anything the format does not allow."""
    if not isinstance(data, dict):
        raise TaskError(f"{source}: expected a JSON object with format, speed and waypoints")
    fmt = data.get("format")
    if fmt != FORMAT:
        raise TaskError(f"{source}: format must be {FORMAT!r}, not {fmt!r}")
    unknown = sorted(set(data) - {"format", "robot", "speed", "waypoints", "objects"})
    if unknown:
        raise TaskError(f"{source}: unknown field {unknown[0]!r} (fields: format, robot, speed, objects, waypoints)")
    objects = _objects(data.get("objects", {}), source)
    robot = data.get("robot")
    if robot is not None and not isinstance(robot, str):
        raise TaskError(f"{source}: robot must be a robot name, not {robot!r}")
    speed = _speed(data.get("speed", 0.5), source)
    raw = data.get("waypoints")
    if not isinstance(raw, list) or not raw:
        raise TaskError(f"{source}: waypoints must be a non-empty list")
    wps = [_waypoint(w, k, source) for k, w in enumerate(raw)]
    if not wps[0].is_action and wps[0].move == "line":
        wps[0].move = "joint"  # the first waypoint is reached from wherever the robot is: a joint move
    names: dict[str, int] = {}
    for k, w in enumerate(wps):
        if w.name in names:
            raise TaskError(f"{source}: waypoint {k + 1} {w.name!r}: the name is already waypoint {names[w.name] + 1}")
        names[w.name] = k
    return Task(wps, speed, robot, source, objects)


def load_task(path) -> Task:
    """Read a `*.task.json` file; TaskError naming file:line:column for bad JSON."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise TaskError(f"{path}: cannot read: {exc.strerror or exc}") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise TaskError(f"{path}:{exc.lineno}:{exc.colno}: invalid JSON: {exc.msg}") from None
    return parse_task(data, str(path))


def _clean(x: float):
    r = round(float(x), 6)
    return int(r) if r == int(r) and abs(r) < 1e15 else r


def task_to_dict(task: Task) -> dict:
    out = []
    for w in task.waypoints:
        d: dict = {"name": w.name}
        if w.action is not None:
            d["action"] = w.action
            if w.object is not None:
                d["object"] = w.object
            if w.action == "wait":
                d["s"] = _clean(w.s)
        else:
            d["move"] = w.move
            if w.pose is not None:
                p: dict = {"link": w.pose.link, "xyz": [_clean(v) for v in w.pose.xyz]}
                if w.pose.rpy is not None:
                    p["rpy"] = [_clean(v) for v in w.pose.rpy]
                d["pose"] = p
            else:
                d["joints"] = {j: _clean(v) for j, v in w.joints.items()}
            if w.blend:
                d["blend"] = _clean(w.blend)
            if w.speed is not None:
                d["speed"] = _clean(w.speed)
        out.append(d)
    data: dict = {"format": FORMAT}
    if task.robot is not None:
        data["robot"] = task.robot
    data["speed"] = _clean(task.speed)
    if task.objects:
        objs = {}
        for name, o in task.objects.items():
            size = [_clean(v * 1000.0) for v in o["size"]]
            objs[name] = {o["kind"]: size[0] if o["kind"] == "sphere" else size,
                          "xyz": [_clean(v * 1000.0) for v in o["xyz"]],
                          "rpy": [_clean(math.degrees(v)) for v in o["rpy"]]}
        data["objects"] = objs
    data["waypoints"] = out
    return data


def dump_task(task: Task) -> str:
    """The task as `cinegen-task/1` JSON text (one waypoint per line)."""
    data = task_to_dict(task)
    head = {k: v for k, v in data.items() if k not in ("waypoints", "objects")}
    if "objects" in data:
        head["objects"] = data["objects"]
    lines = ",\n".join("   " + json.dumps(w) for w in data["waypoints"])
    return json.dumps(head)[:-1] + ',\n "waypoints": [\n' + lines + "\n ]}\n"


def save_task(task: Task, path) -> None:
    """Write the task to `path` at once: into a new file beside it, then put in its place, so
    that a reader (or a crash) never meets half a file and a failed write keeps the old one."""
    path = Path(path)
    text = dump_task(task)
    # open(..., "x") rather than tempfile.mkstemp: the file gets the usual permissions (umask)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{threading.get_ident()}.tmp")
    try:
        with open(tmp, "x", encoding="utf-8") as f:
            f.write(text)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
