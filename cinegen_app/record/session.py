"""`SessionRecorder`: the app's side of a recording (robots, joint names, velocities, GUI text).

The scene owns one. It knows the robots shown (their joint names and kinds, where their text
comes from), turns engine steps into commanded-joint, solver and target samples (the
velocity is the difference of successive commanded q over their stamps), and formats the
status line of the GUI's Record control. Every `on_*` method only enqueues (see `Recorder`).
"""

from __future__ import annotations

import logging
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np

from .recorder import Recorder, RobotSource, joint_names_and_kinds, reading_data, robot_source_from_file, solver_data

log = logging.getLogger(__name__)

DEFAULT_DIRECTORY = "recordings"


@dataclass
class _Robot:
    source: RobotSource
    names: list[str]
    last_q: np.ndarray | None = None
    last_t: float | None = None
    last_targets: Any = None


class SessionRecorder:
    """Start / stop recordings of the robots registered with `add_robot`."""

    def __init__(self, directory: str | os.PathLike = DEFAULT_DIRECTORY, fmt: str = "json",
                 on_error: Callable[[str], Any] | None = None, recorder: Recorder | None = None,
                 clock: Callable[[], float] = time.time):
        self.directory = Path(directory)
        self.fmt = fmt
        self.clock = clock
        self.recorder = recorder or Recorder(on_error=on_error)
        if recorder is not None and on_error is not None:
            self.recorder.on_error = on_error
        self.robots: dict[str, _Robot] = {}

    # -- robots --------------------------------------------------------------------------------
    def add_robot(self, name: str, robot, path: str | os.PathLike | None = None, text: str | None = None,
                  filename: str | None = None) -> None:
        """Register a robot: from its RAFF file `path` (text and graphics files attached), or
        from `text` (e.g. `write_raff(document)`) named `filename`."""
        names, kinds = joint_names_and_kinds(robot)
        if path is not None:
            src = robot_source_from_file(path, robot.name)
        else:
            src = RobotSource(text=text or "", filename=filename or f"{name}.raff", joint_kinds=kinds)
        src.joint_kinds = kinds
        self.robots[name] = _Robot(source=src, names=names)

    def clear_robots(self) -> None:
        self.robots.clear()

    # -- control ------------------------------------------------------------------------------
    @property
    def recording(self) -> bool:
        return self.recorder.recording

    def start(self) -> Path:
        """Start a recording of every registered robot (RecordError when it cannot)."""
        for r in self.robots.values():
            r.last_q = r.last_t = r.last_targets = None
        path = self.recorder.start(self.directory, {n: r.source for n, r in self.robots.items()}, fmt=self.fmt)
        self.recorder.event(self.clock(), "record_start", {"file": path.name})
        return path

    def stop(self) -> Path | None:
        if self.recorder.recording:
            self.recorder.event(self.clock(), "record_stop", {})
        return self.recorder.stop()

    def status_text(self) -> str:
        """One line for the GUI: idle, recording (file, seconds, dropped) or the error."""
        st = self.recorder.status()
        if st["state"] == "error":
            return f"**Recording error**: {st['error']}"
        if st["state"] != "recording":
            return f"Last recording: `{Path(st['path']).name}`" if st["path"] else "Not recording"
        text = f"Recording `{Path(st['path']).name}`: {st['seconds']:.1f} s, {st['written']} messages"
        if st["dropped"]:
            text += f", **{st['dropped']} dropped**"
        return text

    # -- samples (engine thread, sensor threads, GUI callbacks) ---------------------------------
    def on_step(self, robot: str, q, result=None, targets: dict | None = None, stamp: float | None = None) -> None:
        """After an engine step: commanded joints (velocity from the previous step), the solver
        result, and the targets when they changed: {node: (pose 4x4 | (3,), sensor kind,
        translation, rotation)}."""
        r = self.robots.get(robot)
        if r is None or not self.recorder.recording:
            return
        t = self.clock() if stamp is None else float(stamp)
        q = np.array(q, dtype=float)
        v = None
        if r.last_q is not None and r.last_q.shape == q.shape and t > r.last_t:
            v = (q - r.last_q) / (t - r.last_t)
        elif r.last_q is None:
            v = np.zeros_like(q)
        r.last_q, r.last_t = q, t
        self.recorder.joints(robot, "commanded", t, r.names, q, v)
        if result is not None:
            self.recorder.solver(robot, t, solver_data(result))
        if targets is not None and not _same_targets(targets, r.last_targets):
            r.last_targets = {n: (np.array(p, dtype=float), k, a, b) for n, (p, k, a, b) in targets.items()}
            self.recorder.targets(robot, t, [{"node": n, "pose": p, "sensor": k, "translation": a, "rotation": b}
                                             for n, (p, k, a, b) in sorted(targets.items())])

    def on_measured(self, robot: str, names, position, velocity=None, stamp: float | None = None,
                    telemetry: dict | None = None) -> None:
        """A driver's feedback sample (`telemetry`: effort, temperature, fields, units, ack, latency)."""
        if self.recorder.recording:
            self.recorder.joints(robot, "measured", self.clock() if stamp is None else stamp, names, position, velocity,
                                 telemetry)

    def on_reading(self, robot: str, sensor: str, reading, node: int | None = None, buttons=None,
                   stamp: float | None = None) -> None:
        """A raw sensor reading (a `Reading`, or a dict as `Recorder.sensor` takes)."""
        if self.recorder.recording:
            data = reading if isinstance(reading, dict) else reading_data(reading, node, buttons)
            self.recorder.sensor(robot, sensor, self.clock() if stamp is None else stamp, data)

    def event(self, kind: str, robot: str | None = None, stamp: float | None = None, **detail) -> None:
        if self.recorder.recording:
            self.recorder.event(self.clock() if stamp is None else stamp, kind, detail, robot=robot)

    def task(self, robot: str, kind: str, task: dict | None = None, stamp: float | None = None, **detail) -> None:
        """A task event on /<robot>/task (`Recorder.task`)."""
        if self.recorder.recording:
            self.recorder.task(self.clock() if stamp is None else stamp, robot, kind, task, detail)


def _same_targets(a: dict, b: dict | None) -> bool:
    if b is None or set(a) != set(b):
        return False
    for n, (p, k, t, r) in a.items():
        p0, k0, t0, r0 = b[n]
        if (k, t, r) != (k0, t0, r0) or not np.array_equal(np.asarray(p, dtype=float), p0):
            return False
    return True
