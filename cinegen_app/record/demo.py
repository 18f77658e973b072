"""A scripted MiniDelta session recorded through the Recorder: the demo in static/ and test data.

The platform (frame 30) follows a horizontal circle below its home position while the
solver (one `Solver.solve` per sample, from the previous configuration) keeps the three
loops closed; each sample records the commanded joints, the target, the gizmo reading and
the solver status, framed by enable / stop events. `python -m cinegen_app.record.demo OUT_DIR`
writes it (the repository's copy: static/demo/minidelta-demo.mcap).
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np

from .recorder import Recorder, joint_names_and_kinds, robot_source_from_file



def record_demo(directory, seconds: float = 4.0, rate_hz: float = 50.0, radius_m: float = 0.05,
                t0: float = 1_767_225_600.0, fmt: str = "json") -> Path:
    """Record the circle; return the file's path. t0: the recording's clock at the start (s)."""
    from ..kinematics.solver import Solver
    from ..kinematics.tree import Kinematics
    from ..raff.parser import load_raff

    from ..library import robots_dir

    src = robot_source_from_file(robots_dir() / "minidelta.raff")
    robot = load_raff(robots_dir() / "minidelta.raff").robots["minidelta"]
    kin = Kinematics(robot)
    solver = Solver(kin)
    names, _ = joint_names_and_kinds(robot)
    q = kin.home()
    home = kin.forward(q)[30][:3, 3].copy()
    rec = Recorder()
    path = rec.start(directory, {"minidelta": src}, fmt=fmt)
    rec.event(t0, "enable", {"robot": "minidelta"}, robot="minidelta")
    rec.event(t0, "constraint_added", {"node": 30, "sensor": "gizmo"}, robot="minidelta")
    n = int(round(seconds * rate_hz))
    q_prev = q.copy()
    for k in range(n + 1):
        t = t0 + k / rate_hz
        phase = 2.0 * math.pi * k / n
        # a circle through home (phase 0), centred radius_m towards -x
        target = home + radius_m * np.array([math.cos(phase) - 1.0, math.sin(phase), 0.0])
        res = solver.solve(q, targets={30: target})
        q = res.q
        v = (q - q_prev) * rate_hz
        q_prev = q.copy()
        T = np.eye(4)
        T[:3, 3] = target
        rec.sensor("minidelta", "gizmo30", t, {"node": 30, "pose": T})
        rec.targets("minidelta", t, [{"node": 30, "sensor": "gizmo", "pose": target, "translation": 3,
                                      "rotation": 0}])
        rec.joints("minidelta", "commanded", t, names, q, v)
        sv = np.asarray(res.singular_values, dtype=float)
        rec.solver("minidelta", t, {"status": res.status, "loop_error": res.loop_error,
                                    "target_error": res.target_error,
                                    "sigma_min": float(sv.min()) if sv.size else None,
                                    "iterations": res.iterations})
    rec.event(t0 + seconds, "stop", {"reason": "end of the scripted motion"}, robot="minidelta")
    rec.stop()
    st = rec.status()
    if st["error"] or st["dropped"] or st["rejected"]:
        raise RuntimeError(f"demo recording incomplete: {st}")
    return path


if __name__ == "__main__":
    out = Path(sys.argv[1] if len(sys.argv) > 1 else ".")
    print(record_demo(out))
