"""Engine benchmark: tick and solver-step times of the running engine during a scripted gizmo
drag, in-process (Engine thread at 500 Hz + GizmoSensor, no viser), for the MiniDelta and Panda.

This is the figure the GUI shows (engine.stats: "tick median / p99", "solver step median / p99"):
the solver steps once per new gizmo pose, after the engine idled since the previous one, so a
step runs with cold caches. The hot-loop figure of `kinematics_bench` (Solver.step back to back)
is printed beside it for comparison.

    .venv/bin/python benchmarks/engine_bench.py [--quick]
"""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from cinegen_app import load_raff  # noqa: E402
from cinegen_app.engine import Engine  # noqa: E402
from cinegen_app.engine.prepare import warmup  # noqa: E402
from cinegen_app.kinematics import Kinematics, Solver  # noqa: E402
from cinegen_app.rotations import matrix_to_quat_wxyz  # noqa: E402
from cinegen_app.sensors.gizmo import GizmoSensor  # noqa: E402

#: (file, node dragged, translation, rotation): the gizmo each robot's file declares.
ROBOTS = [("minidelta.raff", 30, 3, 0), ("panda.raff", 8, 3, 3)]
#: Gizmo update cadences, s: viser forwards drag updates at display rate (~16 ms); the
#: browser throttles them to ~50 ms.
CADENCES = (0.016, 0.050)


def circle(home: np.ndarray, i: int) -> np.ndarray:
    """The scripted drag: a 10 mm circle around the home pose, 0.05 rad per update."""
    a = i * 0.05
    T = home.copy()
    T[:3, 3] += 0.01 * np.array([math.cos(a) - 1.0, math.sin(a), 0.3 * math.sin(2 * a)])
    return T


def drag(path: Path, node: int, tr: int, rot: int, gap: float, seconds: float, record: bool = False):
    """Run the engine thread while pushing one gizmo pose every `gap` s (then wake(), as the
    scene does); return engine.stats over the drag (warm-up left out). record: the scene's
    step listener feeds a SessionRecorder writing a JSON MCAP file meanwhile."""
    robot = next(iter(load_raff(path).robots.values()))
    kin = Kinematics(robot)
    eng = Engine(kin)
    gizmo = GizmoSensor(1, tr, rot)
    eng.attach(node, gizmo, tr, rot)
    home = eng.poses()[node].copy()
    eng.warmup()
    session, tmp = None, None
    if record:
        import tempfile

        from cinegen_app.record.session import SessionRecorder
        from cinegen_app.scene.panels.recording_panel import step_listener
        tmp = tempfile.TemporaryDirectory()
        session = SessionRecorder(tmp.name)
        session.add_robot(robot.name, robot, path=path)
        eng.on_step = step_listener(session, robot.name)
        session.start()
    eng.start()
    try:
        i = 0
        t_reset = time.monotonic() + 0.5
        reset = False
        t_end = t_reset + seconds
        while time.monotonic() < t_end:
            T = circle(home, i)
            i += 1
            gizmo.push_pose(T[:3, 3], matrix_to_quat_wxyz(T[:3, :3]))
            eng.wake()
            time.sleep(gap)
            if not reset and time.monotonic() >= t_reset:
                eng.reset_stats()
                reset = True
        return eng.stats
    finally:
        eng.stop()
        if session is not None:
            session.stop()
            tmp.cleanup()


def hot_step(path: Path, node: int, tr: int, rot: int, n: int) -> np.ndarray:
    """Solver.step back to back on the same drag (the kinematics_bench protocol)."""
    kin = Kinematics(next(iter(load_raff(path).robots.values())))
    solver = Solver(kin)
    q = kin.home()
    home = kin.forward(q)[node]
    ts = np.empty(n)
    for i in range(n + 50):
        T = circle(home, i)
        target = T[:3, 3].copy() if rot == 0 else T
        t0 = time.perf_counter()
        q = solver.step(q, {node: target}).q
        if i >= 50:
            ts[i - 50] = time.perf_counter() - t0
    return ts


def several(path: Path, gap: float, seconds: float) -> list:
    """Every robot of one file (the four-arm cell), one engine each at 500 Hz, all dragged at
    once (one gizmo pose per robot every `gap` s); engine.stats per robot."""
    doc = load_raff(path)
    engines, gizmos, homes = [], [], []
    for robot in doc.robots.values():
        node = robot.sensor_constraints[0].node
        eng = Engine(Kinematics(robot))
        g = GizmoSensor(1, 3, 3)
        eng.attach(node, g, 3, 3)
        homes.append(eng.poses()[node].copy())
        eng.warmup()
        engines.append(eng)
        gizmos.append(g)
    for eng in engines:
        eng.start()
    try:
        i = 0
        t_reset = time.monotonic() + 1.2
        reset = False
        t_end = t_reset + seconds
        while time.monotonic() < t_end:
            for eng, g, home in zip(engines, gizmos, homes):
                T = circle(home, i)
                g.push_pose(T[:3, 3], matrix_to_quat_wxyz(T[:3, :3]))
                eng.wake()
            i += 1
            time.sleep(gap)
            if not reset and time.monotonic() >= t_reset:
                for eng in engines:
                    eng.reset_stats()
                reset = True
        return [eng.stats for eng in engines]
    finally:
        for eng in engines:
            eng.stop()


class _Busy:
    """A solver that never converges (every tick runs a step) and costs nothing."""

    def step(self, q, targets, locked):
        from types import SimpleNamespace
        return SimpleNamespace(q=np.array(q, dtype=float), status="max_iterations")


class _Still:
    joints = [1, 2, 3]

    def home(self):
        return np.zeros(3)

    def forward(self, q):
        return {k: np.eye(4) for k in range(4)}


def thread_rate(rate: float = 500.0, seconds: float = 2.0) -> str:
    """The engine thread alone: achieved tick rate and process CPU time over wall time (the
    thread sleeps between ticks: the share stays well below 1)."""
    eng = Engine(_Still(), _Busy(), rate=rate)
    cpu0, wall0 = time.process_time(), time.monotonic()
    eng.start()
    time.sleep(seconds)
    eng.stop()
    cpu, wall = time.process_time() - cpu0, time.monotonic() - wall0
    st = eng.stats
    return (f"engine thread at {rate:.0f} Hz for {seconds:.1f} s: {st.rate_hz:.1f} Hz achieved, "
            f"{st.ticks} ticks, tick median {st.step_median_us:.1f} us / p99 {st.step_p99_us:.1f} us, "
            f"CPU {cpu / wall:.2f} of wall time, missed deadlines {st.missed_rate * 100:.1f} % of ticks, "
            f"{st.missed_late_rate * 100:.1f} % by short ticks that woke late "
            "(a solver that costs nothing: the machine's own scheduling delay)")


def run(quick: bool = False) -> str:
    warmup()
    seconds = 1.5 if quick else 4.0
    out = ["engine during a scripted gizmo drag (engine thread 500 Hz, in-process, no viser): "
           "engine.stats as the GUI shows them (idle ticks rehearse the latest step); hot = Solver.step back "
           "to back; ratio = engine step median / hot step median; missed = share of the last 1000 ticks "
           "(in brackets: missed by short ticks that woke late)"]
    out.append(f"{'robot':<10} {'updates':>8} {'record':>6} | {'rate Hz':>7} {'tick med us':>11} {'p99 us':>7} | "
               f"{'step med us':>11} {'p99 us':>7} {'steps':>6} {'rehearsed':>9} | {'hot step med us':>15} "
               f"{'p99 us':>7} | {'ratio':>5} | {'missed':>6}")
    for fname, node, tr, rot in ROBOTS:
        path = REPO / "robots" / fname
        hot = hot_step(path, node, tr, rot, 300 if quick else 2000) * 1e6
        # the 16 ms cadence also while recording (the scene's step listener + SessionRecorder)
        for gap, record in [(g, False) for g in CADENCES] + [(CADENCES[0], True)]:
            st = drag(path, node, tr, rot, gap, seconds, record=record)
            out.append(f"{fname.split('.')[0]:<10} {gap * 1e3:>5.0f} ms {'yes' if record else 'no':>6} | "
                       f"{st.rate_hz:>7.1f} {st.step_median_us:>11.1f} "
                       f"{st.step_p99_us:>7.1f} | {st.solve_median_us:>11.1f} {st.solve_p99_us:>7.1f} "
                       f"{st.solve_count:>6} {st.rehearsals:>9} | {np.median(hot):>15.1f} {np.percentile(hot, 99):>7.1f} | "
                       f"{st.solve_median_us / np.median(hot):>4.1f}x | {st.missed_rate * 100:>5.1f}% "
                       f"({st.missed_late_rate * 100:.1f}%)")
    stats = several(REPO / "robots" / "fourarm.raff", 0.016, seconds)
    out.append("four robots in one scene (robots/fourarm.raff, one engine each at 500 Hz, all dragged, 16 ms): "
               + "; ".join(f"arm{k + 1} {st.rate_hz:.0f} Hz, step med {st.solve_median_us:.0f} us, missed "
                           f"{st.missed_rate * 100:.1f}%" for k, st in enumerate(stats)))
    out.append(thread_rate())
    return "\n".join(out)


if __name__ == "__main__":
    print(run(quick="--quick" in sys.argv))
