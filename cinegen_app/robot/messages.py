"""Joint-state messages of the robot link: the JSON codec, the ROS 2 CDR codec and validation."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field

import numpy as np

__all__ = ["JointState", "MessageError", "encode_json", "decode_json", "encode_ros2", "decode_ros2",
           "validate", "ROS2_TYPE"]

ROS2_TYPE = "sensor_msgs/msg/JointState"


class MessageError(ValueError):
    """A joint-state message that cannot be used; the text says what is wrong with it."""


@dataclass
class JointState:
    """One command or measured state: joint names and SI positions (rad or m) / velocities."""

    stamp: float  # Unix time, s (when the sender produced it)
    name: list[str]
    position: np.ndarray
    velocity: np.ndarray
    seq: int = 0
    received: float = field(default=0.0, compare=False)  # local Unix time of arrival (0 = not received)


def encode_json(state: JointState) -> bytes:
    """`{"seq", "stamp", "name", "position", "velocity"}` as UTF-8 JSON."""
    return json.dumps({"seq": int(state.seq), "stamp": float(state.stamp), "name": list(state.name),
                       "position": [float(x) for x in state.position],
                       "velocity": [float(x) for x in state.velocity]}).encode()


def _number_list(obj: dict, key: str, n: int) -> np.ndarray:
    val = obj.get(key)
    if not isinstance(val, list):
        raise MessageError(f"field {key!r} must be a list of numbers, not {type(val).__name__}")
    if len(val) != n:
        raise MessageError(f"field {key!r} has {len(val)} values for {n} names")
    for i, x in enumerate(val):
        if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
            raise MessageError(f"{key}[{i}] = {x!r} is not a finite number")
    return np.asarray(val, dtype=float)


def decode_json(payload: bytes | str) -> JointState:
    """Parse one JSON message; MessageError says which field is wrong and how."""
    try:
        obj = json.loads(payload)
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise MessageError(f"not JSON: {exc}") from None
    if not isinstance(obj, dict):
        raise MessageError(f"expected a JSON object, got {type(obj).__name__}")
    for key in ("seq", "stamp", "name", "position", "velocity"):
        if key not in obj:
            raise MessageError(f"missing field {key!r}")
    seq = obj["seq"]
    if isinstance(seq, bool) or not isinstance(seq, int):
        raise MessageError(f"field 'seq' must be an integer, not {seq!r}")
    stamp = obj["stamp"]
    if isinstance(stamp, bool) or not isinstance(stamp, (int, float)) or not math.isfinite(stamp):
        raise MessageError(f"field 'stamp' must be a finite number (Unix time, s), not {stamp!r}")
    names = obj["name"]
    if not isinstance(names, list) or not all(isinstance(x, str) for x in names):
        raise MessageError("field 'name' must be a list of strings")
    n = len(names)
    return JointState(float(stamp), list(names), _number_list(obj, "position", n),
                      _number_list(obj, "velocity", n), seq)


def _typestore():
    from rosbags.typesys import Stores, get_typestore  # imported lazily: only the ros2 format needs it
    global _TS
    if _TS is None:
        _TS = get_typestore(Stores.ROS2_HUMBLE)
    return _TS


_TS = None


def encode_ros2(state: JointState) -> bytes:
    """CDR-serialised `sensor_msgs/msg/JointState` (rosbags); `seq` is not part of a ROS 2 message."""
    ts = _typestore()
    T = ts.types["builtin_interfaces/msg/Time"]
    H = ts.types["std_msgs/msg/Header"]
    JS = ts.types[ROS2_TYPE]
    sec = math.floor(state.stamp)
    nsec = min(int(round((state.stamp - sec) * 1e9)), 999_999_999)
    msg = JS(header=H(stamp=T(sec=int(sec), nanosec=nsec), frame_id=""), name=list(state.name),
             position=np.asarray(state.position, dtype=np.float64),
             velocity=np.asarray(state.velocity, dtype=np.float64), effort=np.zeros(0))
    return bytes(ts.serialize_cdr(msg, ROS2_TYPE))


def decode_ros2(payload: bytes) -> JointState:
    """Parse a CDR `sensor_msgs/msg/JointState`; an empty velocity array means zeros."""
    try:
        msg = _typestore().deserialize_cdr(bytes(payload), ROS2_TYPE)
    except Exception as exc:  # rosbags raises several types for truncated / garbage buffers
        raise MessageError(f"not a CDR {ROS2_TYPE}: {exc}") from None
    n = len(msg.name)
    pos = np.asarray(msg.position, dtype=float)
    vel = np.asarray(msg.velocity, dtype=float) if len(msg.velocity) else np.zeros(n)
    obj = {"position": pos.tolist(), "velocity": vel.tolist()}
    return JointState(msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9, list(msg.name),
                      _number_list(obj, "position", n), _number_list(obj, "velocity", n), 0)


def validate(state: JointState, names, lower, upper, tolerance) -> JointState:
    """The state reordered to `names`; MessageError for unknown / missing / repeated names or a
    position outside [lower - tolerance, upper + tolerance] (arrays per joint, SI)."""
    names = list(names)
    known = set(names)
    unknown = [x for x in state.name if x not in known]
    if unknown:
        raise MessageError(f"unknown joint name(s) {unknown} (expected {names})")
    if len(set(state.name)) != len(state.name):
        raise MessageError(f"repeated joint names in {state.name}")
    missing = [x for x in names if x not in set(state.name)]
    if missing:
        raise MessageError(f"missing joint(s) {missing}")
    order = [state.name.index(x) for x in names]
    pos, vel = state.position[order], state.velocity[order]
    lo = np.asarray(lower, dtype=float) - tolerance
    hi = np.asarray(upper, dtype=float) + tolerance
    bad = np.flatnonzero((pos < lo) | (pos > hi))
    if bad.size:
        i = bad[0]
        raise MessageError(f"{names[i]} position {pos[i]:.6g} is outside its limits "
                           f"[{lower[i]:.6g}, {upper[i]:.6g}] by more than {np.broadcast_to(tolerance, pos.shape)[i]:.3g}")
    return JointState(state.stamp, names, pos, vel, state.seq, state.received)
