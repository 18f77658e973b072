"""`--record-format ros2`: a rosbag2 bag (MCAP storage) that `ros2 bag play` accepts.

Written with `rosbags` (its rosbag2 Writer and MCAP storage plugin, CDR serialisation from
its ROS 2 Humble type store; no hand-written serialiser):

- ``/<robot>/joints/commanded`` and ``/<robot>/joints/measured``: ``sensor_msgs/msg/JointState``;
- ``/<robot>/robot_description``: ``std_msgs/msg/String``, the robot's RAFF/URDF text, once at
  the start (the ROS convention for carrying a robot model; a rosbag2 MCAP has no attachments);
- the other channels (targets, sensors, solver, events): ``std_msgs/msg/String`` holding the
  same JSON as the default format.

The bag is a directory ``cinegen-<date>-<robot>/`` with ``metadata.yaml`` (written at stop)
and ``cinegen-<date>-<robot>.mcap``. Chunks are closed and flushed periodically like the JSON
format; after a crash the MCAP keeps the flushed chunks, and ``ros2 bag reindex DIR -s mcap``
rebuilds the missing ``metadata.yaml``. Graphics files are not kept (generated geometry is
drawn on replay).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from . import channels

_TYPESTORE = None


def typestore():
    global _TYPESTORE
    if _TYPESTORE is None:
        from rosbags.typesys import Stores, get_typestore
        _TYPESTORE = get_typestore(Stores.ROS2_HUMBLE)
    return _TYPESTORE


def joint_state_cdr(msg: dict) -> bytes:
    """A channels.joint_state dict as CDR sensor_msgs/msg/JointState."""
    ts = typestore()
    T = ts.types
    st = msg["header"]["stamp"]
    header = T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=int(st["sec"]), nanosec=int(st["nsec"])),
                                      frame_id=str(msg["header"].get("frame_id", "")))
    js = T["sensor_msgs/msg/JointState"](
        header=header, name=list(msg["name"]),
        position=np.array([np.nan if v is None else v for v in msg["position"]], dtype=np.float64),
        velocity=np.array([np.nan if v is None else v for v in msg["velocity"]], dtype=np.float64),
        effort=np.array([np.nan if v is None else v for v in msg.get("effort", [])], dtype=np.float64))
    return bytes(ts.serialize_cdr(js, "sensor_msgs/msg/JointState"))


def string_cdr(text: str) -> bytes:
    ts = typestore()
    return bytes(ts.serialize_cdr(ts.types["std_msgs/msg/String"](data=text), "std_msgs/msg/String"))


class Ros2Backend:
    """The recorder's writer-thread backend for the ros2 format."""

    suffix = ""

    def __init__(self, path: Path, robots: dict, chunk_size: int, started_ns: int):
        from rosbags.rosbag2 import StoragePlugin, Writer

        self.path = path  # the bag directory
        self.writer = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
        # the MCAP file inside the bag is named after the directory
        self.writer.open()
        self.conns: dict[str, object] = {}
        for name, src in robots.items():
            topic = f"/{channels.topic_part(name)}/robot_description"
            self._write(topic, "std_msgs/msg/String", started_ns, string_cdr(src.text))
        self.flush()

    def _conn(self, topic: str, msgtype: str):
        c = self.conns.get(topic)
        if c is None:
            c = self.conns[topic] = self.writer.add_connection(topic, msgtype, typestore=typestore())
        return c

    def _write(self, topic: str, msgtype: str, stamp_ns: int, data: bytes) -> None:
        self.writer.write(self._conn(topic, msgtype), stamp_ns, data)

    def write(self, topic: str, stamp_ns: int, msg: dict) -> None:
        if "/joints/" in topic:
            self._write(topic, "sensor_msgs/msg/JointState", stamp_ns, joint_state_cdr(msg))
        else:
            self._write(topic, "std_msgs/msg/String", stamp_ns, string_cdr(json.dumps(msg, separators=(",", ":"))))

    def flush(self) -> None:
        # rosbags closes an MCAP chunk only at 1 MiB or at close: close it now and flush the file
        # so that a crash keeps what was written (`close_chunk` and `bio` are the storage
        # plugin's attributes; without them the bag is still complete after a clean stop)
        storage = getattr(self.writer, "storage", None)
        chunk = getattr(storage, "chunk", None)
        if chunk is not None and hasattr(storage, "close_chunk") and chunk.bio.tell():
            storage.close_chunk()
            storage.bio.flush()

    def close(self) -> None:
        self.writer.close()

    def abort(self) -> None:
        try:
            self.writer.close()
        except Exception:
            pass
