"""The sensor interface: every input (browser gizmo, Spaceball, Magellan, script) is a Sensor.

A sensor produces `Reading`s and knows nothing of the solver; the engine turns
readings into targets for the node the sensor is attached to (paper, 3.2.3:
"the core of the program remains independent of the input devices drivers").

Two kinds of reading:
- absolute: `pose` is the 4x4 pose (m) the node should take, in the robot's base frame
  (the browser gizmo);
- relative: `delta` is a motion increment (dx, dy, dz in m, rx, ry, rz in rad, a rotation
  vector) since the previous reading, expressed in `frame`: "world" (robot base),
  "link" (the node's own frame) or "camera" (`camera_R` is base_R_camera) — 6-dof devices.
`events` carries button actions ("rezero", "toggle_mode", "reset", ...).
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, field

import numpy as np

FRAMES = ("world", "link", "camera")


@dataclass(frozen=True)
class Reading:
    pose: np.ndarray | None = None  # (4, 4) absolute target, base frame, m
    delta: np.ndarray | None = None  # (6,) increment: m and rad (rotation vector)
    frame: str = "world"  # frame of `delta`: one of FRAMES
    camera_R: np.ndarray | None = None  # (3, 3) base_R_camera when frame == "camera"
    events: tuple[str, ...] = ()
    timestamp: float = 0.0  # time.monotonic() when produced


class Sensor:
    """Base class: a thread-safe mailbox of readings.

    Producers (a viser callback, a serial reader thread) call `push`; the engine calls
    `read` once per tick and gets everything accumulated since the last call merged into
    one reading (newest absolute pose wins, deltas add up, events concatenate).
    """

    device = "generic"
    #: Whoever pushes into this sensor calls the engine's `wake()` afterwards (the scene does for a
    #: gizmo); an engine in another process then needs not poll it (`engine.remote`).
    wakes_engine = False

    def __init__(self, sensor_id: int, translation: int = 3, rotation: int = 3, name: str | None = None):
        if not (0 <= translation <= 3 and 0 <= rotation <= 3):
            raise ValueError(f"sensor {sensor_id}: translation and rotation must be 0..3")
        self.id = sensor_id
        self.translation = translation
        self.rotation = rotation
        self.name = name or f"{self.device} {sensor_id}"
        self.status = "ok"  # "ok" | "connecting" | "disconnected" | "error: ..."
        self._lock = threading.Lock()
        self._pose: np.ndarray | None = None
        self._delta = np.zeros(6)
        self._has_delta = False
        self._frame = "world"
        self._camera_R: np.ndarray | None = None
        self._events: list[str] = []
        self._stamp = 0.0

    # -- producer side -------------------------------------------------------------------
    def push(self, reading: Reading) -> None:
        with self._lock:
            if reading.pose is not None:
                self._pose = np.array(reading.pose, dtype=float)
            if reading.delta is not None:
                if self._has_delta and reading.frame != self._frame:
                    # frame changed mid-tick: keep the newest frame only
                    self._delta = np.zeros(6)
                self._delta = self._delta + np.asarray(reading.delta, dtype=float)
                self._has_delta = True
                self._frame = reading.frame
                self._camera_R = reading.camera_R
            self._events.extend(reading.events)
            self._stamp = max(self._stamp, reading.timestamp)

    # -- consumer side -------------------------------------------------------------------
    def read(self) -> Reading | None:
        """Everything since the last call, merged; None when nothing happened."""
        with self._lock:
            if self._pose is None and not self._has_delta and not self._events:
                return None
            out = Reading(
                pose=self._pose,
                delta=self._delta.copy() if self._has_delta else None,
                frame=self._frame,
                camera_R=self._camera_R,
                events=tuple(self._events),
                timestamp=self._stamp,
            )
            self._pose = None
            self._delta = np.zeros(6)
            self._has_delta = False
            self._events = []
            return out

    # -- lifecycle -----------------------------------------------------------------------
    def start(self) -> None:
        """Begin producing (open a port, start a thread). Default: nothing to do."""

    def close(self) -> None:
        """Stop producing and release resources (join threads, close ports)."""


@dataclass
class SensorInfo:
    """What the GUI shows about a sensor."""

    id: int
    name: str
    device: str
    status: str
    translation: int
    rotation: int
    extra: dict = field(default_factory=dict)
