"""Recording cost: enqueue time on the caller's thread, writer throughput, a 500 Hz loop with and without.

- enqueue: `Recorder.joints` and `SessionRecorder.on_step` for the MiniDelta's 15 joints, timed one call at a time on the
  calling thread (what the engine thread pays per tick);
- throughput: samples per second the writer thread encodes and writes (JSON and ros2),
  from the first enqueue to the end of `stop()` with a queue large enough to hold them all;
- loop: the MiniDelta's `Solver.step` paced at 500 Hz for a few seconds, target moving on a
  circle, without and with one `joints` + one `solver` sample per tick: achieved rate and
  99th percentile of the tick time.
"""

from __future__ import annotations

import math
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from cinegen_app.record.recorder import Recorder, joint_names_and_kinds, robot_source_from_file  # noqa: E402

MINIDELTA = ROOT / "robots" / "minidelta.raff"


def _enqueue(n: int) -> tuple[float, float]:
    src = robot_source_from_file(MINIDELTA)
    rec = Recorder(queue_size=n + 10)
    with tempfile.TemporaryDirectory() as d:
        rec.start(d, {"minidelta": src})
        names = [f"joint{k}" for k in range(15)]
        q = np.linspace(-1, 1, 15)
        v = np.zeros(15)
        times = np.empty(n)
        for k in range(n):
            t0 = time.perf_counter()
            rec.joints("minidelta", "commanded", 1000.0 + k * 0.002, names, q, v)
            times[k] = time.perf_counter() - t0
        rec.stop()
    return float(np.median(times) * 1e6), float(np.percentile(times, 99) * 1e6)


def _on_step(n: int) -> tuple[float, float]:
    """SessionRecorder.on_step (joints + solver + unchanged targets) per call, on the caller."""
    from cinegen_app.kinematics.solver import Solver
    from cinegen_app.kinematics.tree import Kinematics
    from cinegen_app.raff.parser import load_raff
    from cinegen_app.record.session import SessionRecorder

    robot = load_raff(MINIDELTA).robots["minidelta"]
    kin = Kinematics(robot)
    q = kin.home()
    T = kin.forward(q)[30]
    res = Solver(kin).step(q, {30: T[:3, 3]})
    with tempfile.TemporaryDirectory() as d:
        s = SessionRecorder(d, recorder=Recorder(queue_size=3 * n + 10))
        s.add_robot("minidelta", robot, path=MINIDELTA)
        s.start()
        times = np.empty(n)
        for k in range(n):
            t0 = time.perf_counter()
            s.on_step("minidelta", q, res, {30: (T, "gizmo", 3, 0)}, stamp=1000.0 + k * 0.002)
            times[k] = time.perf_counter() - t0
        s.stop()
    return float(np.median(times) * 1e6), float(np.percentile(times, 99) * 1e6)


def _throughput(n: int, fmt: str) -> float:
    src = robot_source_from_file(MINIDELTA)
    rec = Recorder(queue_size=n + 10)
    with tempfile.TemporaryDirectory() as d:
        rec.start(d, {"minidelta": src}, fmt=fmt)
        names = [f"joint{k}" for k in range(15)]
        q = np.linspace(-1, 1, 15)
        t0 = time.perf_counter()
        for k in range(n):
            rec.joints("minidelta", "commanded", 1000.0 + k * 0.002, names, q, q)
        rec.stop()
        dt = time.perf_counter() - t0
        assert rec.status()["written"] == n and rec.status()["dropped"] == 0
    return n / dt


def _loop(seconds: float, record: bool) -> tuple[float, float, int]:
    from cinegen_app.kinematics.solver import Solver
    from cinegen_app.kinematics.tree import Kinematics
    from cinegen_app.raff.parser import load_raff

    robot = load_raff(MINIDELTA).robots["minidelta"]
    kin = Kinematics(robot)
    solver = Solver(kin)
    names, _ = joint_names_and_kinds(robot)
    q = kin.home()
    home = kin.forward(q)[30][:3, 3].copy()
    solver.step(q, {30: home})  # compile
    rec = Recorder()
    d = tempfile.TemporaryDirectory()
    if record:
        rec.start(d.name, {"minidelta": robot_source_from_file(MINIDELTA)})
    period = 1.0 / 500.0
    ticks = []
    start = time.perf_counter()
    deadline = start
    k = 0
    while time.perf_counter() - start < seconds:
        t0 = time.perf_counter()
        ph = 2 * math.pi * k / 1000.0
        res = solver.step(q, {30: home + 0.04 * np.array([math.cos(ph) - 1, math.sin(ph), 0.0])})
        q = res.q
        if record:
            now = time.time()
            rec.joints("minidelta", "commanded", now, names, q, None)
            rec.solver("minidelta", now, {"status": res.status, "loop_error": res.loop_error,
                                          "target_error": res.target_error})
        ticks.append(time.perf_counter() - t0)
        k += 1
        deadline += period
        time.sleep(max(0.0, deadline - time.perf_counter()))
    elapsed = time.perf_counter() - start
    written = 0
    if record:
        rec.stop()
        written = rec.status()["written"]
    d.cleanup()
    return k / elapsed, float(np.percentile(ticks, 99) * 1e6), written


def run(quick: bool = False) -> str:
    n = 20_000 if quick else 100_000
    med, p99 = _enqueue(n)
    lines = ["| measure | value |", "|---|---|",
             f"| enqueue `joints` (15 joints), median | {med:.1f} us |",
             f"| enqueue `joints` (15 joints), p99 | {p99:.1f} us |"]
    med, p99 = _on_step(n // 4)
    lines.append(f"| `SessionRecorder.on_step` (joints + solver + targets check), median / p99 | {med:.1f} / {p99:.1f} us |")
    for fmt in ("json", "ros2"):
        lines.append(f"| writer throughput, {fmt} | {_throughput(n // 2, fmt):,.0f} samples/s |")
    secs = 2.0 if quick else 5.0
    for record in (False, True):
        rate, p99t, written = _loop(secs, record)
        label = "with recording" if record else "without recording"
        lines.append(f"| 500 Hz MiniDelta loop {label}: rate / tick p99 | {rate:.1f} Hz / {p99t:.0f} us"
                     + (f" ({written} messages written) |" if record else " |"))
    return "\n".join(lines)


if __name__ == "__main__":
    print(run(quick="--quick" in sys.argv))
