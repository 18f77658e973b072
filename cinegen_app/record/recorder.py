"""`Recorder`: one MCAP file per session, written by its own thread from a bounded queue.

The caller (the engine thread, a viser callback) only enqueues plain data: every public
method returns at once, never blocks and never raises. A full queue drops the sample and
counts it (`status()["dropped"]`). The writer thread encodes the messages (JSON by default,
CDR with ``fmt="ros2"``, see `ros2.py`), writes them in small MCAP chunks and flushes every
`flush_interval` seconds, so a crash or SIGKILL leaves a file readable up to the last flushed
chunk (read it with `reader.open_recording`, which streams and tolerates a missing end).

A write error (a full disk, a removed USB stick) stops the recording: the status says
``"error"`` with the message, `on_error(message)` is called once from the writer thread, and
the caller keeps running; later samples are ignored.

File name: ``cinegen-<YYYYmmdd-HHMMSS>-<robot>[+<robot>...].mcap`` in the given directory
(``-1``, ``-2``... appended if it exists). Each robot's RAFF/URDF text and the graphics files
it references are attachments ``robots/<robot>/<relative path>``, so the file alone replays.
"""

from __future__ import annotations

import json
import logging
import os
import queue
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from . import channels

log = logging.getLogger(__name__)

#: MCAP chunk size, bytes: small, so little is lost when the process dies mid-chunk.
CHUNK_SIZE = 32 * 1024
#: The writer closes the current chunk and flushes the file at least this often, s.
FLUSH_INTERVAL_S = 0.5
#: Samples waiting for the writer thread; one more is dropped (and counted).
QUEUE_SIZE = 20_000
#: Graphics files larger than this are not attached (the robot then replays without them).
MAX_ASSET_BYTES = 20 * 1024 * 1024
FORMATS = ("json", "ros2")
PROFILE = "cinegen"

_STOP = object()


class RecordError(RuntimeError):
    """A recording cannot start (bad directory, unknown format, already recording)."""


@dataclass
class RobotSource:
    """What a recording keeps of one robot so that the file alone replays it."""

    text: str  # the RAFF (or URDF) text
    filename: str  # its file name, e.g. "minidelta.raff"
    assets: dict[str, bytes] = field(default_factory=dict)  # graphics files by path relative to it
    joint_kinds: dict[str, str] = field(default_factory=dict)  # joint name -> revolute | prismatic


def joint_names_and_kinds(robot) -> tuple[list[str], dict[str, str]]:
    """Joint names (the model's `joint_name`, in kinematics column order) and their kinds."""
    from ..kinematics.tree import Kinematics

    kin = Kinematics(robot)
    names = [robot.node(j).joint_name for j in kin.joints]
    return names, {n: robot.node(j).joint for n, j in zip(names, kin.joints)}


def robot_source_from_file(path: str | os.PathLike, robot_name: str | None = None,
                           xacro_args: dict[str, str] | None = None) -> RobotSource:
    """A RobotSource from a robot file: its text, the graphics files below its folder, joint kinds.

    RAFF and URDF files are kept as they are; a xacro file is kept expanded (as the URDF it
    gives with `xacro_args`), since its includes would not resolve on replay."""
    from ..loading import load_robot

    path = Path(path)
    filename = path.name
    if path.suffix.lower() == ".xacro":
        from ..urdf.reading import expand_xacro
        text = expand_xacro(path, xacro_args)
        filename = path.stem + ".urdf"
    else:
        text = path.read_text()
    doc = load_robot(path, xacro_args)
    robots = list(doc.robots.values())
    robot = doc.robots[robot_name] if robot_name else robots[0]
    folder = path.absolute().parent
    assets: dict[str, bytes] = {}
    for r in robots:
        nodes = [r.node(0)] + list(r.links.values()) + list(r.frames.values())
        for node in nodes:
            for fn in getattr(node, "filenames", []) or []:
                fp = Path(fn)
                try:
                    rel = fp.absolute().relative_to(folder).as_posix()
                except ValueError:
                    continue  # outside the robot's folder: it would not resolve on replay
                if rel in assets or not fp.is_file() or fp.stat().st_size > MAX_ASSET_BYTES:
                    continue
                assets[rel] = fp.read_bytes()
    _, kinds = joint_names_and_kinds(robot)
    return RobotSource(text=text, filename=filename, assets=assets, joint_kinds=kinds)


def session_name(robots, when: float | None = None) -> str:
    stamp = time.strftime("%Y%m%d-%H%M%S", time.localtime(when if when is not None else time.time()))
    names = "+".join(channels.topic_part(r) for r in robots) or "session"
    return f"cinegen-{stamp}-{names}"


def _free_path(directory: Path, stem: str, suffix: str) -> Path:
    p = directory / f"{stem}{suffix}"
    k = 1
    while p.exists():
        p = directory / f"{stem}-{k}{suffix}"
        k += 1
    return p


class JsonBackend:
    """MCAP with JSON messages and JSON-Schema schemas (runs on the writer thread only)."""

    suffix = ".mcap"

    def __init__(self, path: Path, robots: dict[str, RobotSource], open_file: Callable,
                 chunk_size: int, started_ns: int):
        from mcap.writer import CompressionType, Writer

        self.path = path
        self.file = open_file(path)
        self.writer = Writer(self.file, chunk_size=chunk_size, compression=CompressionType.ZSTD)
        self.writer.start(profile=PROFILE, library="cinegen")
        self.schemas: dict[str, int] = {}
        self.channels: dict[str, int] = {}
        self.kinds = {channels.topic_part(n): dict(src.joint_kinds) for n, src in robots.items()}
        self.writer.add_metadata("cinegen", {
            "robots": json.dumps(list(robots)), "format": "json", "started_ns": str(started_ns)})
        for name, src in robots.items():
            self.writer.add_metadata(f"robot/{name}", {
                "filename": src.filename, "joint_kinds": json.dumps(src.joint_kinds)})
            self.writer.add_attachment(started_ns, started_ns, f"robots/{name}/{src.filename}",
                                       _media_type(src.filename), src.text.encode())
            for rel, data in src.assets.items():
                self.writer.add_attachment(started_ns, started_ns, f"robots/{name}/{rel}",
                                           "application/octet-stream", data)
        self.flush()

    def channel(self, topic: str) -> int:
        cid = self.channels.get(topic)
        if cid is None:
            schema = channels.schema_of(topic)
            sid = self.schemas.get(schema)
            if sid is None:
                sid = self.schemas[schema] = self.writer.register_schema(
                    schema, "jsonschema", channels.schema_bytes(schema))
            meta = {}
            robot = topic.split("/")[1]
            if "/joints/" in topic and robot in self.kinds:
                meta = {"joint_kinds": json.dumps(self.kinds[robot])}
            cid = self.channels[topic] = self.writer.register_channel(topic, "json", sid, meta)
        return cid

    def write(self, topic: str, stamp_ns: int, msg: dict) -> None:
        self.writer.add_message(self.channel(topic), stamp_ns, channels.encode(msg), stamp_ns)

    def flush(self) -> None:
        self.writer.flush()

    def close(self) -> None:
        try:
            self.writer.finish()
        finally:
            self.file.close()

    def abort(self) -> None:
        try:
            self.file.close()
        except Exception:
            pass


def _media_type(filename: str) -> str:
    low = filename.lower()
    if low.endswith(".urdf") or low.endswith(".xacro") or low.endswith(".xml"):
        return "application/xml"
    return "text/x-raff" if low.endswith(".raff") else "text/plain"


class Recorder:
    """Records one session at a time; see the module docstring for the guarantees."""

    def __init__(self, *, queue_size: int = QUEUE_SIZE, flush_interval: float = FLUSH_INTERVAL_S,
                 chunk_size: int = CHUNK_SIZE, on_error: Callable[[str], Any] | None = None,
                 open_file: Callable[[Path], Any] | None = None):
        self.queue_size = int(queue_size)
        self.flush_interval = float(flush_interval)
        self.chunk_size = int(chunk_size)
        self.on_error = on_error
        self.open_file = open_file or (lambda p: open(p, "wb"))
        self._lock = threading.Lock()
        self._q: queue.Queue | None = None
        self._thread: threading.Thread | None = None
        self._path: Path | None = None
        self._fmt = "json"
        self._state = "idle"  # idle | recording | stopping | error
        self._error: str | None = None
        self._written = 0
        self._flushed = 0  # messages in the file as of the last flush (what survives a crash)
        self._dropped = 0
        self._rejected = 0
        self._last_rejected: str | None = None
        self._started = 0.0

    # -- control (GUI / CLI threads) ----------------------------------------------------------
    def start(self, directory: str | os.PathLike, robots: dict[str, Any], fmt: str = "json") -> Path:
        """Open a new recording in `directory` (created if missing); return its path.

        robots: {name: RobotSource | (text, filename)}. Raises RecordError when it cannot
        start (already recording, unknown format, directory not writable)."""
        if fmt not in FORMATS:
            raise RecordError(f"record format must be one of {FORMATS}, got {fmt!r}")
        with self._lock:
            if self._state in ("recording", "stopping"):
                raise RecordError(f"already recording to {self._path}")
        srcs = {str(n): (s if isinstance(s, RobotSource) else RobotSource(text=s[0], filename=s[1]))
                for n, s in robots.items()}
        directory = Path(directory)
        try:
            directory.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise RecordError(f"cannot create the recording directory {directory}: {exc.strerror or exc}") from None
        started = time.time()
        started_ns = channels.to_ns(started)
        stem = session_name(srcs, started)
        try:
            if fmt == "ros2":
                from .ros2 import Ros2Backend
                path = _free_path(directory, stem, "")
                backend = Ros2Backend(path, srcs, self.chunk_size, started_ns)
            else:
                path = _free_path(directory, stem, JsonBackend.suffix)
                backend = JsonBackend(path, srcs, self.open_file, self.chunk_size, started_ns)
        except OSError as exc:
            raise RecordError(f"cannot write a recording in {directory}: {exc.strerror or exc}") from None
        q: queue.Queue = queue.Queue(maxsize=self.queue_size)
        with self._lock:
            self._q, self._path, self._fmt = q, backend.path, fmt
            self._state, self._error = "recording", None
            self._written = self._flushed = self._dropped = self._rejected = 0
            self._last_rejected = None
            self._started = time.monotonic()
        self._thread = threading.Thread(target=self._run, args=(q, backend), name="cinegen-recorder",
                                        daemon=True)
        self._thread.start()
        return backend.path

    def stop(self, timeout: float = 10.0) -> Path | None:
        """Finish the file (summary and index written) and return its path (None if idle)."""
        with self._lock:
            q, t, path = self._q, self._thread, self._path
            if self._state == "recording":
                self._state = "stopping"
        if q is None or t is None:
            return path
        try:
            q.put(_STOP, timeout=timeout)
        except queue.Full:  # the writer is stuck (a hung disk): give up on a clean end
            log.error("recorder: the writer thread does not drain its queue; %s is left unfinished", path)
        t.join(timeout)
        with self._lock:
            self._q, self._thread = None, None
            if self._state == "stopping":
                self._state = "idle"
        return path

    def status(self) -> dict:
        with self._lock:
            q = self._q
            return {
                "state": self._state,
                "recording": self._state == "recording",
                "path": str(self._path) if self._path else None,
                "format": self._fmt,
                "written": self._written,
                "flushed": self._flushed,
                "dropped": self._dropped,
                "rejected": self._rejected,
                "last_rejected": self._last_rejected,
                "queued": q.qsize() if q is not None else 0,
                "error": self._error,
                "seconds": (time.monotonic() - self._started) if self._state == "recording" else 0.0,
            }

    @property
    def recording(self) -> bool:
        return self._state == "recording"

    # -- samples (any thread; never block, never raise) --------------------------------------
    def joints(self, robot: str, kind: str, stamp: float, names, position, velocity=None,
               telemetry: dict | None = None) -> bool:
        """A JointState sample: kind "commanded" or "measured"; SI units (rad, m); `telemetry`
        the measured extras (`channels.joint_state`)."""
        if self._state != "recording":
            return False
        try:
            topic = channels.joints_topic(robot, kind)
            vel = None if velocity is None else np.array(velocity, dtype=float)
            tel = None if not telemetry else _snapshot({k: v for k, v in telemetry.items() if k not in ("fields", "units")})
            if tel is not None and telemetry.get("fields"):
                tel["fields"] = {k: np.array(v, dtype=float) for k, v in telemetry["fields"].items()}
                tel["units"] = dict(telemetry.get("units") or {})
            item = (topic, channels.to_ns(stamp), "joints", (tuple(names), np.array(position, dtype=float), vel, tel))
        except Exception as exc:
            return self._reject(f"joints {robot!r} {kind!r}: {exc}")
        return self._put(item)

    def targets(self, robot: str, stamp: float, targets: list) -> bool:
        """The active sensor constraints: [{node, sensor, pose (4x4 | (3,)), translation, rotation}]."""
        if self._state != "recording":
            return False
        try:
            snap = [dict(t, pose=np.array(t["pose"], dtype=float)) for t in targets]
            item = (channels.targets_topic(robot), channels.to_ns(stamp), "targets", snap)
        except Exception as exc:
            return self._reject(f"targets {robot!r}: {exc}")
        return self._put(item)

    def sensor(self, robot: str, sensor_name: str, stamp: float, data: dict) -> bool:
        """A raw reading: {node?, pose?, delta?, frame?, buttons?, events?}."""
        if self._state != "recording":
            return False
        try:
            item = (channels.sensor_topic(robot, sensor_name), channels.to_ns(stamp), "sensor",
                    (str(sensor_name), _snapshot(data)))
        except Exception as exc:
            return self._reject(f"sensor {robot!r} {sensor_name!r}: {exc}")
        return self._put(item)

    def solver(self, robot: str, stamp: float, data: dict) -> bool:
        """{status, loop_error, target_error, sigma_min, iterations} (m, m, -, -)."""
        if self._state != "recording":
            return False
        try:
            item = (channels.solver_topic(robot), channels.to_ns(stamp), "solver", dict(data))
        except Exception as exc:
            return self._reject(f"solver {robot!r}: {exc}")
        return self._put(item)

    def event(self, stamp: float, kind: str, detail: dict | None = None, robot: str | None = None) -> bool:
        """An event on /events (enable, stop, reload, constraint_added, link_lost...)."""
        if self._state != "recording":
            return False
        try:
            item = (channels.EVENTS_TOPIC, channels.to_ns(stamp), "event", (str(kind), _snapshot(detail or {}), robot))
        except Exception as exc:
            return self._reject(f"event {kind!r}: {exc}")
        return self._put(item)

    def task(self, stamp: float, robot: str, kind: str, task: dict | None = None,
             detail: dict | None = None) -> bool:
        """A task event on /<robot>/task: kind "task" with the task file's content at its start,
        then its events (segment, paused, resumed, done, stopped...)."""
        if self._state != "recording":
            return False
        try:
            item = (channels.task_topic(robot), channels.to_ns(stamp), "task",
                    (str(kind), task, _snapshot(detail or {})))
        except Exception as exc:
            return self._reject(f"task {kind!r}: {exc}")
        return self._put(item)

    def _put(self, item) -> bool:
        q = self._q
        if q is None:
            return False
        try:
            q.put_nowait(item)
            return True
        except queue.Full:
            with self._lock:
                self._dropped += 1
            return False

    def _reject(self, why: str) -> bool:
        with self._lock:
            self._rejected += 1
            self._last_rejected = why
        return False

    # -- the writer thread --------------------------------------------------------------------
    def _run(self, q: queue.Queue, backend) -> None:
        last_flush = time.monotonic()
        pending = False
        try:
            while True:
                try:
                    item = q.get(timeout=self.flush_interval)
                except queue.Empty:
                    item = None
                if item is _STOP:
                    backend.close()
                    with self._lock:
                        self._flushed = self._written
                    return
                if item is not None:
                    topic, stamp_ns, what, payload = item
                    try:
                        msg = _build(what, stamp_ns, payload)
                    except (ValueError, TypeError, KeyError) as exc:
                        self._reject(f"{topic}: {exc}")
                        msg = None
                    if msg is not None:
                        backend.write(topic, stamp_ns, msg)
                        pending = True
                        with self._lock:
                            self._written += 1
                now = time.monotonic()
                if pending and now - last_flush >= self.flush_interval:
                    with self._lock:
                        written = self._written
                    backend.flush()
                    last_flush, pending = now, False
                    with self._lock:
                        self._flushed = written
        except Exception as exc:  # OSError (disk full...) or anything the writer raises
            self._fail(exc, backend, q)

    def _fail(self, exc: BaseException, backend, q: queue.Queue) -> None:
        what = f"{exc.strerror} ({type(exc).__name__} {exc.errno})" if isinstance(exc, OSError) and exc.strerror \
            else f"{type(exc).__name__}: {exc}"
        msg = f"recording to {self._path} stopped: {what}"
        log.error("%s", msg)
        with self._lock:
            self._state = "error"
            self._error = msg
        backend.abort()
        while True:  # let a stop() waiting on a full queue through
            try:
                q.get_nowait()
            except queue.Empty:
                break
        if self.on_error is not None:
            try:
                self.on_error(msg)
            except Exception:
                log.exception("recorder on_error callback")


def _snapshot(data: dict) -> dict:
    """A copy the caller may keep mutating (arrays copied)."""
    return {k: (np.array(v, dtype=float) if isinstance(v, np.ndarray) else
                list(v) if isinstance(v, (list, tuple)) else v) for k, v in dict(data).items()}


def _build(what: str, stamp_ns: int, payload) -> dict:
    if what == "joints":
        names, pos, vel, tel = payload
        return channels.joint_state(stamp_ns, names, pos, vel, tel)
    if what == "targets":
        return channels.targets_msg(stamp_ns, payload)
    if what == "sensor":
        return channels.sensor_msg(stamp_ns, payload[0], payload[1])
    if what == "solver":
        return channels.solver_msg(stamp_ns, payload)
    if what == "event":
        kind, detail, robot = payload
        return channels.event_msg(stamp_ns, kind, detail, robot)
    if what == "task":
        kind, task, detail = payload
        return channels.task_msg(stamp_ns, kind, task, detail)
    raise ValueError(f"unknown sample {what!r}")


# -- adapters for the app: its objects to the plain data the methods above take --------------

def solver_data(result) -> dict:
    """A solver result (status, loop_error, target_error, singular_values, iterations) as the
    dict `Recorder.solver` takes; sigma_min is the smallest singular value (None without targets)."""
    sv = getattr(result, "singular_values", None)
    sv = np.asarray(sv, dtype=float).reshape(-1) if sv is not None else np.zeros(0)
    return {"status": getattr(result, "status", ""), "loop_error": getattr(result, "loop_error", None),
            "target_error": getattr(result, "target_error", None),
            "sigma_min": float(sv.min()) if sv.size else None,
            "iterations": getattr(result, "iterations", None)}


def reading_data(reading, node: int | None = None, buttons=None) -> dict:
    """A sensor Reading (pose, delta, frame, events) as the dict `Recorder.sensor` takes."""
    return {"node": node, "pose": getattr(reading, "pose", None), "delta": getattr(reading, "delta", None),
            "frame": getattr(reading, "frame", None) if getattr(reading, "delta", None) is not None else None,
            "events": list(getattr(reading, "events", ()) or ()), "buttons": buttons}
