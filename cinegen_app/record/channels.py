"""The recording's channel table: topic names, JSON schemas and the messages written on them.

Every channel is JSON-encoded (MCAP message encoding ``json``) and described by a JSON
Schema (schema encoding ``jsonschema``), so Foxglove and any MCAP reader show it without
plugins. Units are SI (rad, m, rad/s, m/s), like ROS: the GUI units (deg, mm) appear only in
the CSV export.

| topic                         | schema                   | one message per              |
|-------------------------------|--------------------------|------------------------------|
| ``/<robot>/joints/commanded`` | ``sensor_msgs/JointState``| engine tick / command sent   |
| ``/<robot>/joints/measured``  | ``sensor_msgs/JointState``| driver feedback sample       |
|                               | (+ temperature, fields, units, ack, latency when the robot sent them) |  |
| ``/<robot>/targets``          | ``cinegen/Targets``       | tick where a target changed  |
| ``/<robot>/sensors/<sensor>`` | ``cinegen/SensorReading`` | raw reading of one sensor    |
| ``/<robot>/solver``           | ``cinegen/SolverStatus``  | solver step                  |
| ``/events``                   | ``cinegen/Event``         | operator or system event     |

Stamps are seconds (float, any epoch; the app uses ``time.time()``); on the wire they are a
``header.stamp`` of ``sec`` and ``nsec`` as in ROS, and the MCAP log time in nanoseconds.
"""

from __future__ import annotations

import json
import math
import re
from typing import Any, Iterable

import numpy as np

JOINT_KINDS = ("commanded", "measured")
#: Events the app records (free-form kinds are accepted too; these are the documented ones).
EVENT_KINDS = ("start", "stop", "enable", "disable", "estop", "reload", "constraint_added",
               "constraint_removed", "link_lost", "link_restored", "error", "record_start",
               "record_stop")

_STAMP = {
    "type": "object",
    "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}},
    "required": ["sec", "nsec"],
}
_HEADER = {
    "type": "object",
    "properties": {"stamp": _STAMP, "frame_id": {"type": "string"}},
    "required": ["stamp"],
}
_NUMBERS = {"type": "array", "items": {"type": "number"}}
_POSE = {
    "type": "object",
    "description": "pose in the robot base frame: position m, orientation quaternion",
    "properties": {
        "position": {"type": "object", "properties": {k: {"type": "number"} for k in "xyz"}},
        "orientation": {"type": "object", "properties": {k: {"type": "number"} for k in "xyzw"}},
    },
}

#: Schema name -> JSON Schema (draft 2020-12 subset that Foxglove reads).
SCHEMAS: dict[str, dict] = {
    "sensor_msgs/JointState": {
        "title": "sensor_msgs/JointState",
        "description": "joint positions (rad or m) and velocities (rad/s or m/s), as sensor_msgs/JointState; "
                       "a measured state adds what the robot sent: effort (N·m or N), temperature (°C), "
                       "fields (other per-joint series) with their units, ack (the seq of the last command "
                       "applied) and latency (the link's measured round trip, s)",
        "type": "object",
        "properties": {
            "header": _HEADER,
            "name": {"type": "array", "items": {"type": "string"}},
            "position": _NUMBERS,
            "velocity": _NUMBERS,
            "effort": {**_NUMBERS, "description": "N·m (revolute) or N (prismatic) per joint; empty: not sent"},
            "temperature": {**_NUMBERS, "description": "°C per joint"},
            "fields": {"type": "object", "description": "other per-joint series by name",
                       "additionalProperties": _NUMBERS},
            "units": {"type": "object", "description": "units of the fields", "additionalProperties": {"type": "string"}},
            "ack": {"type": "integer", "description": "seq of the last command the robot has applied"},
            "latency": {"type": "number", "description": "median round trip of the link, s"},
        },
        "required": ["header", "name", "position", "velocity"],
    },
    "cinegen/Targets": {
        "title": "cinegen/Targets",
        "description": "the active sensor constraints: node, target pose, sensor kind",
        "type": "object",
        "properties": {
            "header": _HEADER,
            "targets": {"type": "array", "items": {
                "type": "object",
                "properties": {
                    "node": {"type": "integer"},
                    "sensor": {"type": "string", "description": "gizmo, spaceball, magellan, ..."},
                    "pose": _POSE,
                    "translation": {"type": "integer"},
                    "rotation": {"type": "integer"},
                },
                "required": ["node", "sensor", "pose"],
            }},
        },
        "required": ["header", "targets"],
    },
    "cinegen/SensorReading": {
        "title": "cinegen/SensorReading",
        "description": "a raw sensor reading: an absolute pose (gizmo) or a 6-dof increment and buttons",
        "type": "object",
        "properties": {
            "header": _HEADER,
            "sensor": {"type": "string"},
            "node": {"type": ["integer", "null"]},
            "pose": _POSE,
            "delta": {"type": "array", "items": {"type": "number"}, "description": "dx dy dz m, rx ry rz rad"},
            "frame": {"type": "string", "description": "world, link or camera"},
            "buttons": {"type": "array", "items": {"type": "integer"}},
            "events": {"type": "array", "items": {"type": "string"}},
        },
        "required": ["header", "sensor"],
    },
    "cinegen/SolverStatus": {
        "title": "cinegen/SolverStatus",
        "description": "one solver step: status, loop error m, target error m, smallest singular value",
        "type": "object",
        "properties": {
            "header": _HEADER,
            "status": {"type": "string"},
            "loop_error": {"type": ["number", "null"]},
            "target_error": {"type": ["number", "null"]},
            "sigma_min": {"type": ["number", "null"]},
            "iterations": {"type": ["integer", "null"]},
        },
        "required": ["header", "status"],
    },
    "cinegen/TaskEvent": {
        "title": "cinegen/TaskEvent",
        "description": "a task's life on the robot: kind 'task' with the whole task (cinegen-task/1, mm and "
                       "degrees) when it starts, then its events (segment, waypoint, paused, resumed, done, stopped...)",
        "type": "object",
        "properties": {
            "header": _HEADER,
            "kind": {"type": "string"},
            "task": {"type": ["object", "null"], "description": "the task file's content (kind 'task')"},
            "detail": {"type": "object"},
        },
        "required": ["header", "kind"],
    },
    "cinegen/Event": {
        "title": "cinegen/Event",
        "description": "an operator or system event (enable, stop, reload, constraint added/removed, link lost...)",
        "type": "object",
        "properties": {
            "header": _HEADER,
            "kind": {"type": "string"},
            "robot": {"type": ["string", "null"]},
            "detail": {"type": "object"},
        },
        "required": ["header", "kind"],
    },
}

_TOPIC_PART = re.compile(r"[^A-Za-z0-9_]+")


def topic_part(name: str) -> str:
    """A robot or sensor name usable as one topic path component (ROS 2 topic rules)."""
    s = _TOPIC_PART.sub("_", str(name)).strip("_")
    if not s:
        return "unnamed"
    return s if not s[0].isdigit() else f"_{s}"


def joints_topic(robot: str, kind: str) -> str:
    if kind not in JOINT_KINDS:
        raise ValueError(f"joint channel kind must be one of {JOINT_KINDS}, got {kind!r}")
    return f"/{topic_part(robot)}/joints/{kind}"


def targets_topic(robot: str) -> str:
    return f"/{topic_part(robot)}/targets"


def sensor_topic(robot: str, sensor: str) -> str:
    return f"/{topic_part(robot)}/sensors/{topic_part(sensor)}"


def solver_topic(robot: str) -> str:
    return f"/{topic_part(robot)}/solver"


def task_topic(robot: str) -> str:
    return f"/{topic_part(robot)}/task"


EVENTS_TOPIC = "/events"


def schema_of(topic: str) -> str:
    """The schema name of a topic of the table above."""
    if topic == EVENTS_TOPIC:
        return "cinegen/Event"
    if "/joints/" in topic:
        return "sensor_msgs/JointState"
    if topic.endswith("/targets"):
        return "cinegen/Targets"
    if "/sensors/" in topic:
        return "cinegen/SensorReading"
    if topic.endswith("/solver"):
        return "cinegen/SolverStatus"
    if topic.endswith("/task"):
        return "cinegen/TaskEvent"
    raise ValueError(f"{topic!r} is not a recording channel")


def schema_bytes(name: str) -> bytes:
    return json.dumps(SCHEMAS[name], separators=(",", ":")).encode()


# -- message builders (run on the writer thread: plain data in, dicts out) ---------------------

def stamp_dict(stamp_ns: int) -> dict:
    return {"sec": int(stamp_ns // 1_000_000_000), "nsec": int(stamp_ns % 1_000_000_000)}


def to_ns(stamp: float) -> int:
    """Seconds (float) to integer nanoseconds; not finite or negative -> ValueError."""
    s = float(stamp)
    if not math.isfinite(s) or s < 0:
        raise ValueError(f"stamp must be a finite number of seconds >= 0, got {stamp!r}")
    return int(round(s * 1e9))


def _num(x: Any) -> float | None:
    """A JSON-safe float: NaN and inf become null (JSON has neither)."""
    if x is None:
        return None
    v = float(x)
    return v if math.isfinite(v) else None


def _nums(xs: Iterable) -> list:
    return [_num(v) for v in np.asarray(xs, dtype=float).reshape(-1)]


def pose_dict(T: Any) -> dict:
    """A 4x4 base_T_node (or a position (3,)) as a geometry_msgs/Pose-like dict."""
    from scipy.spatial.transform import Rotation

    A = np.asarray(T, dtype=float)
    if A.shape == (3,):
        p, q = A, np.array([0.0, 0.0, 0.0, 1.0])
    elif A.shape == (4, 4):
        p = A[:3, 3]
        q = Rotation.from_matrix(A[:3, :3]).as_quat()  # x y z w
    else:
        raise ValueError(f"a pose is a 4x4 matrix or a position (3,), got shape {A.shape}")
    return {"position": dict(zip("xyz", _nums(p))), "orientation": dict(zip("xyzw", _nums(q)))}


def pose_matrix(d: dict) -> np.ndarray:
    """The inverse of `pose_dict`: a 4x4 matrix."""
    from scipy.spatial.transform import Rotation

    T = np.eye(4)
    p, o = d.get("position", {}), d.get("orientation", {})
    T[:3, 3] = [float(p.get(k) or 0.0) for k in "xyz"]
    q = [float(o.get(k) or 0.0) for k in "xyzw"]
    if np.linalg.norm(q) > 0:
        T[:3, :3] = Rotation.from_quat(q).as_matrix()
    return T


def joint_state(stamp_ns: int, names, position, velocity, telemetry: dict | None = None) -> dict:
    """`telemetry`: {"effort", "temperature", "fields", "units", "ack", "latency"}, each optional."""
    names = [str(n) for n in names]
    pos = _nums(position)
    vel = _nums(velocity) if velocity is not None else []
    if len(pos) != len(names) or (vel and len(vel) != len(names)):
        raise ValueError(f"joint state: {len(names)} names, {len(pos)} positions, {len(vel)} velocities")
    msg = {"header": {"stamp": stamp_dict(stamp_ns), "frame_id": ""}, "name": names,
           "position": pos, "velocity": vel, "effort": []}
    tel = telemetry or {}
    for key in ("effort", "temperature"):
        if tel.get(key) is not None:
            msg[key] = _nums(tel[key])
            if len(msg[key]) != len(names):
                raise ValueError(f"joint state: {len(names)} names, {len(msg[key])} {key} values")
    if tel.get("fields"):
        msg["fields"] = {str(k): _nums(v) for k, v in tel["fields"].items()}
        msg["units"] = {str(k): str(u) for k, u in (tel.get("units") or {}).items()}
    if tel.get("ack") is not None:
        msg["ack"] = int(tel["ack"])
    if tel.get("latency") is not None:
        msg["latency"] = float(tel["latency"])
    return msg


def telemetry_of(state, latency: float | None = None) -> dict:
    """The `telemetry` argument of `joint_state` from a robot link JointState."""
    return {"effort": state.effort, "temperature": state.temperature, "fields": dict(state.fields),
            "units": dict(state.units), "ack": state.ack, "latency": latency}


def targets_msg(stamp_ns: int, targets: list) -> dict:
    """targets: dicts with node, sensor, pose (4x4, (3,) or a pose dict), translation, rotation."""
    out = []
    for t in targets:
        pose = t.get("pose")
        out.append({
            "node": int(t["node"]),
            "sensor": str(t.get("sensor", "")),
            "pose": pose if isinstance(pose, dict) else pose_dict(pose),
            "translation": int(t.get("translation", 3)),
            "rotation": int(t.get("rotation", 3)),
        })
    return {"header": {"stamp": stamp_dict(stamp_ns), "frame_id": "base"}, "targets": out}


def sensor_msg(stamp_ns: int, sensor: str, data: dict) -> dict:
    msg: dict = {"header": {"stamp": stamp_dict(stamp_ns), "frame_id": "base"}, "sensor": str(sensor)}
    if data.get("node") is not None:
        msg["node"] = int(data["node"])
    if data.get("pose") is not None:
        pose = data["pose"]
        msg["pose"] = pose if isinstance(pose, dict) else pose_dict(pose)
    if data.get("delta") is not None:
        msg["delta"] = _nums(data["delta"])
    if data.get("frame") is not None:
        msg["frame"] = str(data["frame"])
    if data.get("buttons") is not None:
        msg["buttons"] = [int(b) for b in data["buttons"]]
    if data.get("events"):
        msg["events"] = [str(e) for e in data["events"]]
    return msg


def solver_msg(stamp_ns: int, data: dict) -> dict:
    it = data.get("iterations")
    return {"header": {"stamp": stamp_dict(stamp_ns), "frame_id": ""},
            "status": str(data.get("status", "")),
            "loop_error": _num(data.get("loop_error")),
            "target_error": _num(data.get("target_error")),
            "sigma_min": _num(data.get("sigma_min")),
            "iterations": None if it is None else int(it)}


def task_msg(stamp_ns: int, kind: str, task: dict | None, detail: dict | None) -> dict:
    return {"header": {"stamp": stamp_dict(stamp_ns), "frame_id": ""}, "kind": str(kind),
            "task": _jsonable(task) if task is not None else None, "detail": _jsonable(detail or {})}


def event_msg(stamp_ns: int, kind: str, detail: dict | None, robot: str | None = None) -> dict:
    return {"header": {"stamp": stamp_dict(stamp_ns), "frame_id": ""}, "kind": str(kind),
            "robot": robot, "detail": _jsonable(detail or {})}


def _jsonable(x: Any) -> Any:
    """Detail values made JSON-safe (numpy arrays and scalars, paths, non-finite floats)."""
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        return _num(x)
    if x is None or isinstance(x, str):
        return x
    return str(x)


def encode(msg: dict) -> bytes:
    return json.dumps(msg, separators=(",", ":"), allow_nan=False).encode()
