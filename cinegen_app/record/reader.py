"""Open a recording (JSON MCAP or rosbag2 MCAP): robots, joint samples as arrays, events, targets.

Reads the file as a stream with the `mcap` package's `StreamReader` (no summary or index
needed), so a file cut short by a crash opens and yields everything up to its last complete
chunk; `Recording.truncated` then says so and `problem` says what was wrong at the end.
"""

from __future__ import annotations

import json
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import channels
from .recorder import RobotSource


class RecordingError(ValueError):
    """The file is not a readable recording."""


@dataclass
class JointSeries:
    """Joint samples of one channel: t (N,) s, position / velocity (N, n) SI, names (n); a
    measured channel adds the telemetry the robot sent: `series` name -> (N, n) (effort,
    temperature, each named field; NaN where a sample lacks it), their `units`, and per sample
    `ack` and `latency` (NaN where absent)."""

    names: list[str]
    t: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    series: dict[str, np.ndarray] = field(default_factory=dict)
    units: dict[str, str] = field(default_factory=dict)
    ack: np.ndarray | None = None
    latency: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.t)


@dataclass
class Recording:
    path: Path
    fmt: str  # "json" | "ros2"
    robots: dict[str, RobotSource]  # by robot name as recorded
    joints: dict[tuple[str, str], JointSeries]  # (robot topic name, "commanded" | "measured")
    messages: dict[str, list[tuple[float, dict]]]  # every other topic: [(t s, decoded message)]
    counts: dict[str, int]  # messages per topic
    truncated: bool = False
    problem: str | None = None
    _tmp: list = field(default_factory=list, repr=False)

    @property
    def events(self) -> list[tuple[float, dict]]:
        return self.messages.get(channels.EVENTS_TOPIC, [])

    def targets(self, robot: str) -> list[tuple[float, dict]]:
        return self.messages.get(channels.targets_topic(robot), [])

    def task(self, robot: str) -> list[tuple[float, dict]]:
        """The robot's task channel: (t, {"kind", "task", "detail"}), the task first."""
        return self.messages.get(channels.task_topic(robot), [])

    def solver(self, robot: str) -> list[tuple[float, dict]]:
        return self.messages.get(channels.solver_topic(robot), [])

    def sensor(self, robot: str, sensor: str) -> list[tuple[float, dict]]:
        return self.messages.get(channels.sensor_topic(robot, sensor), [])

    def series(self, robot: str, kind: str = "commanded") -> JointSeries | None:
        return self.joints.get((channels.topic_part(robot), kind))

    @property
    def start(self) -> float:
        ts = [s.t[0] for s in self.joints.values() if len(s)] + [m[0][0] for m in self.messages.values() if m]
        return float(min(ts)) if ts else 0.0

    @property
    def end(self) -> float:
        ts = [s.t[-1] for s in self.joints.values() if len(s)] + [m[-1][0] for m in self.messages.values() if m]
        return float(max(ts)) if ts else 0.0

    def extract(self, robot: str) -> Path:
        """Write the robot's attached text and graphics files to a temporary folder; return
        the text's path there (load it with `load_raff`). Removed when this object is."""
        src = self.robots[robot]
        tmp = tempfile.TemporaryDirectory(prefix="cinegen-replay-")
        self._tmp.append(tmp)
        root = Path(tmp.name)
        for rel, data in src.assets.items():
            dst = _inside(root, rel)
            dst.parent.mkdir(parents=True, exist_ok=True)
            dst.write_bytes(data)
        main = _inside(root, src.filename)
        main.write_text(src.text)
        return main

    def load_document(self, robot: str):
        """The robot's document, parsed from the attached text (graphics files resolved):
        RAFF, or URDF when the attached file name says so (`loading.load_robot`)."""
        from ..loading import load_robot

        return load_robot(self.extract(robot))


def _inside(root: Path, rel: str) -> Path:
    """root/rel, refusing names that climb out of root (an attachment name is untrusted)."""
    p = (root / rel).resolve()
    if root.resolve() not in p.parents:
        raise RecordingError(f"attachment name {rel!r} points outside the extraction folder")
    return p


def _mcap_file(path: Path) -> Path:
    if path.is_dir():  # a rosbag2 bag: the .mcap inside
        files = sorted(path.glob("*.mcap"))
        if not files:
            raise RecordingError(f"{path}: a directory without an .mcap file")
        return files[0]
    return path


def open_recording(path: str | os.PathLike) -> Recording:
    """Read a whole recording; a truncated file yields what it holds (see `truncated`)."""
    from mcap.records import Attachment, Channel, Message, Metadata, Schema
    from mcap.stream_reader import StreamReader

    path = Path(path)
    fpath = _mcap_file(path)
    schemas: dict[int, Schema] = {}
    chans: dict[int, Channel] = {}
    raw: dict[str, list[tuple[int, dict]]] = {}
    attachments: dict[str, bytes] = {}
    meta: dict[str, dict] = {}
    truncated, problem = False, None
    fmt = "json"
    try:
        with open(fpath, "rb") as f:
            try:
                for rec in StreamReader(f, validate_crcs=True).records:
                    if isinstance(rec, Schema):
                        schemas[rec.id] = rec
                    elif isinstance(rec, Channel):
                        chans[rec.id] = rec
                    elif isinstance(rec, Attachment):
                        attachments[rec.name] = bytes(rec.data)
                    elif isinstance(rec, Metadata):
                        meta[rec.name] = dict(rec.metadata)
                    elif isinstance(rec, Message):
                        ch = chans.get(rec.channel_id)
                        if ch is None:
                            continue
                        if ch.message_encoding == "cdr":
                            fmt = "ros2"
                        msg = _decode(ch, schemas.get(ch.schema_id), rec.data)
                        raw.setdefault(ch.topic, []).append((rec.log_time, msg))
            except Exception as exc:  # a cut-off record at the end (crash): keep what was read
                truncated, problem = True, f"{type(exc).__name__}: {exc}"
    except OSError as exc:
        raise RecordingError(f"{path}: {exc.strerror or exc}") from None
    if not chans and not attachments and problem:
        raise RecordingError(f"{path}: not an MCAP recording ({problem})")

    robots = _robots(attachments, meta, raw)
    joints: dict[tuple[str, str], JointSeries] = {}
    messages: dict[str, list[tuple[float, dict]]] = {}
    counts = {t: len(v) for t, v in raw.items()}
    for topic, items in raw.items():
        parts = topic.strip("/").split("/")
        if len(parts) == 3 and parts[1] == "joints" and parts[2] in channels.JOINT_KINDS:
            joints[(parts[0], parts[2])] = _series(items)
        elif not topic.endswith("/robot_description"):
            messages[topic] = [(ns * 1e-9, m) for ns, m in items]
    return Recording(path=path, fmt=fmt, robots=robots, joints=joints, messages=messages, counts=counts,
                     truncated=truncated, problem=problem)


def _decode(ch, schema, data: bytes) -> dict:
    if ch.message_encoding == "json":
        return json.loads(bytes(data))
    if ch.message_encoding == "cdr" and schema is not None:
        from .ros2 import typestore
        ts = typestore()
        m = ts.deserialize_cdr(bytes(data), schema.name)
        if schema.name == "sensor_msgs/msg/JointState":
            st = m.header.stamp
            return {"header": {"stamp": {"sec": st.sec, "nsec": st.nanosec}}, "name": list(m.name),
                    "position": [float(v) for v in m.position], "velocity": [float(v) for v in m.velocity],
                    "effort": [float(v) for v in m.effort]}
        if schema.name == "std_msgs/msg/String":
            try:
                return json.loads(m.data)
            except ValueError:
                return {"data": m.data}
    return {"undecoded": len(data), "encoding": ch.message_encoding}


def _series(items: list[tuple[int, dict]]) -> JointSeries:
    names = list(items[0][1].get("name", [])) if items else []
    n = len(names)
    t = np.array([ns * 1e-9 for ns, _ in items])
    pos = np.full((len(items), n), np.nan)
    vel = np.full((len(items), n), np.nan)
    for k, (_, m) in enumerate(items):
        if list(m.get("name", [])) != names:  # a joint set change (reload): map by name
            idx = {nm: i for i, nm in enumerate(m.get("name", []))}
            for j, nm in enumerate(names):
                if nm in idx:
                    pos[k, j] = _f(m["position"][idx[nm]])
                    if len(m.get("velocity", [])) > idx[nm]:
                        vel[k, j] = _f(m["velocity"][idx[nm]])
            continue
        p = m.get("position", [])
        v = m.get("velocity", [])
        if len(p) == n:
            pos[k] = [_f(x) for x in p]
        if len(v) == n:
            vel[k] = [_f(x) for x in v]
    return _telemetry(JointSeries(names=names, t=t, position=pos, velocity=vel), items)


def _telemetry(js: JointSeries, items: list[tuple[int, dict]]) -> JointSeries:
    """The measured extras of each sample, mapped by joint name."""
    n, N = len(js.names), len(items)
    col = {nm: j for j, nm in enumerate(js.names)}
    ack, lat = np.full(N, np.nan), np.full(N, np.nan)
    for k, (_, m) in enumerate(items):
        per = {}
        if m.get("effort"):
            per["effort"] = m["effort"]
        if m.get("temperature"):
            per["temperature"] = m["temperature"]
        per.update(m.get("fields") or {})
        js.units.update(m.get("units") or {})
        names = list(m.get("name", []))
        for key, vals in per.items():
            if not isinstance(vals, list) or len(vals) != len(names):
                continue
            arr = js.series.get(key)
            if arr is None:
                arr = js.series[key] = np.full((N, n), np.nan)
            for i, nm in enumerate(names):
                if nm in col:
                    arr[k, col[nm]] = _f(vals[i])
        if isinstance(m.get("ack"), int):
            ack[k] = m["ack"]
        if isinstance(m.get("latency"), (int, float)):
            lat[k] = m["latency"]
    if np.isfinite(ack).any():
        js.ack = ack
    if np.isfinite(lat).any():
        js.latency = lat
    return js


def _f(x) -> float:
    return float("nan") if x is None else float(x)


def _robots(attachments: dict[str, bytes], meta: dict[str, dict], raw: dict) -> dict[str, RobotSource]:
    out: dict[str, RobotSource] = {}
    for key, m in meta.items():
        if not key.startswith("robot/"):
            continue
        name = key[len("robot/"):]
        fn = m.get("filename", "")
        prefix = f"robots/{name}/"
        text = attachments.get(prefix + fn, b"").decode(errors="replace")
        assets = {k[len(prefix):]: v for k, v in attachments.items() if k.startswith(prefix) and k != prefix + fn}
        try:
            kinds = json.loads(m.get("joint_kinds", "{}"))
        except ValueError:
            kinds = {}
        out[name] = RobotSource(text=text, filename=fn, assets=assets, joint_kinds=kinds)
    for topic, items in raw.items():  # rosbag2: /<robot>/robot_description
        if topic.endswith("/robot_description") and items:
            name = topic.strip("/").split("/")[0]
            if name not in out:
                text = items[0][1].get("data", "") if "data" in items[0][1] else ""
                out[name] = RobotSource(text=text, filename=f"{name}.raff" if "RAFF" in text[:4096] else f"{name}.urdf")
    return out
