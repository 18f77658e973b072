"""Record a short session to an MCAP file and read it back.

`SessionRecorder` (cinegen_app/record/session.py, docs/recording.md) is what the app records
with: here it records a scripted two-second MiniDelta session (the platform, frame 30, led
around a 30 mm circle by one real-time `Solver.step` per 20 ms tick, as the engine does),
with its commanded joints, solver status, targets and events. `open_recording` reads the
file back: the channels and their message counts, the joint series as arrays, and the robot
rebuilt from the file's own attachment, whose forward kinematics shows where the platform was.

Run from the repository root (the file goes to DIR, default a new temporary folder):

    .venv/bin/python examples/03_record_and_read_back.py [DIR]
"""

from __future__ import annotations

import math
import sys
import tempfile

import numpy as np

from cinegen_app import Kinematics, Solver, load_robot
from cinegen_app.record import SessionRecorder, open_recording

ROBOT_FILE, PLATFORM, RATE_HZ, TICKS, RADIUS_M = "robots/minidelta.raff", 30, 50.0, 100, 0.03


def main() -> None:
    directory = sys.argv[1] if len(sys.argv) > 1 else tempfile.mkdtemp(prefix="cinegen-example-")
    robot = load_robot(ROBOT_FILE).robots["minidelta"]
    kin, now = Kinematics(robot), [1_767_225_600.0]  # the session's clock (s): 2026-01-01
    solver = Solver(kin)
    session = SessionRecorder(directory, clock=lambda: now[0])
    session.add_robot("minidelta", robot, path=ROBOT_FILE)  # attaches the file and its meshes
    path = session.start()
    session.event("enable", robot="minidelta")
    q = kin.home()
    centre = kin.forward(q)[PLATFORM][:3, 3] - [RADIUS_M, 0.0, 0.0]  # a circle through home
    for k in range(1, TICKS + 1):
        now[0] += 1.0 / RATE_HZ
        a = 2.0 * math.pi * k / TICKS
        goal = centre + RADIUS_M * np.array([math.cos(a), math.sin(a), 0.0])
        result = solver.step(q, {PLATFORM: goal})
        q = result.q
        session.on_step("minidelta", q, result, targets={PLATFORM: (goal, "gizmo", 3, 0)})
    session.event("stop", robot="minidelta", reason="end of the scripted circle")
    session.stop()
    print(f"recorded {path}")

    rec = open_recording(path)
    print(f"format {rec.fmt}, robots {list(rec.robots)}, {rec.end - rec.start:.2f} s, "
          f"truncated {rec.truncated}")
    for topic, count in sorted(rec.counts.items()):
        print(f"  {topic}: {count} messages")
    print(f"total: {sum(rec.counts.values())} messages")
    series = rec.series("minidelta", "commanded")
    print(f"commanded joints: {len(series)} samples x {len(series.names)} joints {series.names[:3]}...")
    print("events: " + ", ".join(m["kind"] for _, m in rec.events))

    # The robot as the file holds it (its attached RAFF text), and the last recorded joints.
    replayed = Kinematics(rec.load_document("minidelta").robots["minidelta"])
    at_end = replayed.forward(series.position[-1])[PLATFORM][:3, 3]
    last_goal = rec.targets("minidelta")[-1][1]["targets"][0]["pose"]["position"]
    goal = np.array([last_goal[k] for k in "xyz"])
    print(f"platform at the last sample: [{', '.join(f'{v * 1000.0:.4f}' for v in at_end)}] mm, "
          f"{np.linalg.norm(at_end - goal) * 1000.0:.4f} mm from the last target")


if __name__ == "__main__":
    main()
