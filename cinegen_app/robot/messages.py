"""Joint-state messages of the robot link: the JSON codec, the ROS 2 CDR codecs and validation.

Beside `seq`, `stamp`, `name`, `position`, `velocity` a measured state may carry the optional
telemetry `effort` (N·m or N per joint), `temperature` (°C per joint), `fields` (any other
per-joint numeric series, `{"current": [...]}`, with optional `"units": {"current": "A"}`) and
`ack` (the `seq` of the last command the robot has applied)."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field

import numpy as np

__all__ = ["JointState", "MessageError", "encode_json", "decode_json", "encode_ros2", "decode_ros2",
           "encode_dynamic", "decode_dynamic", "validate", "ROS2_TYPE", "DYNAMIC_TYPE", "OPTIONAL_SERIES"]

ROS2_TYPE = "sensor_msgs/msg/JointState"
#: ROS 2 (control_msgs) message of the per-joint extras in `--zenoh-format ros2`
DYNAMIC_TYPE = "control_msgs/msg/DynamicJointState"
#: the optional per-joint series with a fixed meaning, and their units
OPTIONAL_SERIES = {"effort": "N·m or N", "temperature": "°C"}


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
    effort: np.ndarray | None = None  # N·m (revolute) or N (prismatic) per joint, when sent
    temperature: np.ndarray | None = None  # °C per joint, when sent
    fields: dict[str, np.ndarray] = field(default_factory=dict)  # other per-joint series by name
    units: dict[str, str] = field(default_factory=dict)  # units of `fields` where the sender gave them
    ack: int | None = None  # seq of the last command the robot has applied, when sent

    def series(self) -> dict[str, np.ndarray]:
        """Every optional per-joint series it carries: effort, temperature, then the named fields."""
        out = {}
        if self.effort is not None:
            out["effort"] = self.effort
        if self.temperature is not None:
            out["temperature"] = self.temperature
        out.update(self.fields)
        return out


def encode_json(state: JointState) -> bytes:
    """`{"seq", "stamp", "name", "position", "velocity"}` (and the optional `effort`,
    `temperature`, `fields`, `units`, `ack` when set) as UTF-8 JSON."""
    obj = {"seq": int(state.seq), "stamp": float(state.stamp), "name": list(state.name),
           "position": [float(x) for x in state.position],
           "velocity": [float(x) for x in state.velocity]}
    if state.effort is not None:
        obj["effort"] = [float(x) for x in state.effort]
    if state.temperature is not None:
        obj["temperature"] = [float(x) for x in state.temperature]
    if state.fields:
        obj["fields"] = {k: [float(x) for x in v] for k, v in state.fields.items()}
        if state.units:
            obj["fields"]["units"] = dict(state.units)
    if state.ack is not None:
        obj["ack"] = int(state.ack)
    return json.dumps(obj).encode()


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
    st = JointState(float(stamp), list(names), _number_list(obj, "position", n),
                    _number_list(obj, "velocity", n), seq)
    for key in ("effort", "temperature"):
        if key in obj:
            setattr(st, key, _number_list(obj, key, n))
    if "fields" in obj:
        st.fields, st.units = _fields(obj["fields"], n)
    if "ack" in obj:
        ack = obj["ack"]
        if isinstance(ack, bool) or not isinstance(ack, int):
            raise MessageError(f"field 'ack' must be an integer (a command's seq), not {ack!r}")
        st.ack = ack
    return st


def _fields(val, n: int) -> tuple[dict[str, np.ndarray], dict[str, str]]:
    """`{"current": [...], "units": {"current": "A"}}` -> (series, units)."""
    if not isinstance(val, dict):
        raise MessageError(f"field 'fields' must be an object of per-joint lists, not {type(val).__name__}")
    units = val.get("units", {})
    if not isinstance(units, dict) or not all(isinstance(u, str) for u in units.values()):
        raise MessageError("fields.units must be an object of strings, e.g. {\"current\": \"A\"}")
    series = {}
    for key, lst in val.items():
        if key == "units":
            continue
        if not key or key in ("position", "velocity") or key in OPTIONAL_SERIES:
            raise MessageError(f"fields.{key}: reserved or empty name (send effort / temperature at the top level)")
        series[key] = _number_list(val, key, n)
    unknown = [k for k in units if k not in series]
    if unknown:
        raise MessageError(f"fields.units names {unknown}, which are not fields")
    return series, {k: str(u) for k, u in units.items()}


def _typestore():
    from rosbags.typesys import Stores, get_typestore  # imported lazily: only the ros2 format needs it
    global _TS
    if _TS is None:
        _TS = get_typestore(Stores.ROS2_HUMBLE)
    return _TS


_TS = None

# control_msgs is not in rosbags' stores: its two definitions (ROS 2 Humble), registered on first use
_DYNAMIC_MSGS = {
    "control_msgs/msg/InterfaceValue": "string[] interface_names\nfloat64[] values\n",
    DYNAMIC_TYPE: "std_msgs/Header header\nstring[] joint_names\ncontrol_msgs/InterfaceValue[] interface_values\n",
}


def _dynamic_typestore():
    ts = _typestore()
    if DYNAMIC_TYPE not in ts.types:
        from rosbags.typesys import get_types_from_msg
        types = {}
        for name, text in _DYNAMIC_MSGS.items():
            types.update(get_types_from_msg(text, name))
        ts.register(types)
    return ts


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
             velocity=np.asarray(state.velocity, dtype=np.float64),
             effort=np.zeros(0) if state.effort is None else np.asarray(state.effort, dtype=np.float64))
    return bytes(ts.serialize_cdr(msg, ROS2_TYPE))


def encode_dynamic(state: JointState) -> bytes:
    """CDR `control_msgs/msg/DynamicJointState` of the state's temperature and named fields (one
    interface per series, named as in JSON; `ack` as an interface `ack` of every joint)."""
    ts = _dynamic_typestore()
    T = ts.types["builtin_interfaces/msg/Time"]
    H = ts.types["std_msgs/msg/Header"]
    IV = ts.types["control_msgs/msg/InterfaceValue"]
    series = {k: v for k, v in state.series().items() if k != "effort"}
    if state.ack is not None:
        series["ack"] = np.full(len(state.name), float(state.ack))
    sec = math.floor(state.stamp)
    nsec = min(int(round((state.stamp - sec) * 1e9)), 999_999_999)
    values = [IV(interface_names=list(series), values=np.array([series[k][j] for k in series], dtype=np.float64))
              for j in range(len(state.name))]
    msg = ts.types[DYNAMIC_TYPE](header=H(stamp=T(sec=int(sec), nanosec=nsec), frame_id=""),
                                 joint_names=list(state.name), interface_values=values)
    return bytes(ts.serialize_cdr(msg, DYNAMIC_TYPE))


def decode_dynamic(payload: bytes) -> tuple[list[str], dict[str, np.ndarray], int | None]:
    """Parse a CDR `control_msgs/msg/DynamicJointState`: (joint names, series by interface name
    (NaN where a joint lacks one), ack). Interface `temperature` is the temperature; `ack`, if
    every joint gives the same integer, the acknowledged command seq."""
    try:
        msg = _dynamic_typestore().deserialize_cdr(bytes(payload), DYNAMIC_TYPE)
    except Exception as exc:
        raise MessageError(f"not a CDR {DYNAMIC_TYPE}: {exc}") from None
    names = list(msg.joint_names)
    if len(msg.interface_values) != len(names):
        raise MessageError(f"{len(msg.interface_values)} interface_values for {len(names)} joint_names")
    keys: list[str] = []
    for iv in msg.interface_values:
        if len(iv.interface_names) != len(iv.values):
            raise MessageError(f"{len(iv.values)} values for interface_names {list(iv.interface_names)}")
        keys += [k for k in iv.interface_names if k not in keys]
    series = {k: np.full(len(names), np.nan) for k in keys}
    for j, iv in enumerate(msg.interface_values):
        for k, v in zip(iv.interface_names, iv.values):
            series[k][j] = float(v)
    ack = None
    if "ack" in series:
        a = series.pop("ack")
        if not (np.all(a == a[0]) and np.isfinite(a[0]) and a[0] == int(a[0])):
            raise MessageError(f"interface 'ack' must be one integer for every joint, not {a.tolist()}")
        ack = int(a[0])
    for k, v in series.items():
        if not np.isfinite(v).all():
            raise MessageError(f"interface {k!r} is missing or not finite for some joints")
    return names, series, ack


def decode_ros2(payload: bytes) -> JointState:
    """Parse a CDR `sensor_msgs/msg/JointState`; an empty velocity array means zeros; an effort
    array of the names' length is the effort."""
    try:
        msg = _typestore().deserialize_cdr(bytes(payload), ROS2_TYPE)
    except Exception as exc:  # rosbags raises several types for truncated / garbage buffers
        raise MessageError(f"not a CDR {ROS2_TYPE}: {exc}") from None
    n = len(msg.name)
    pos = np.asarray(msg.position, dtype=float)
    vel = np.asarray(msg.velocity, dtype=float) if len(msg.velocity) else np.zeros(n)
    obj = {"position": pos.tolist(), "velocity": vel.tolist(), "effort": np.asarray(msg.effort, dtype=float).tolist()}
    st = JointState(msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9, list(msg.name),
                    _number_list(obj, "position", n), _number_list(obj, "velocity", n), 0)
    if len(msg.effort):
        st.effort = _number_list(obj, "effort", n)
    return st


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
    return JointState(state.stamp, names, pos, vel, state.seq, state.received,
                      None if state.effort is None else state.effort[order],
                      None if state.temperature is None else state.temperature[order],
                      {k: v[order] for k, v in state.fields.items()}, dict(state.units), state.ack)
