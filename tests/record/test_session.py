"""SessionRecorder with the real Engine: a scripted gizmo drag, recorded tick by tick."""

from __future__ import annotations

import numpy as np

from cinegen_app.engine import Engine
from cinegen_app.kinematics.tree import Kinematics
from cinegen_app.raff.parser import load_raff
from cinegen_app.record.reader import open_recording
from cinegen_app.record.session import SessionRecorder
from cinegen_app.sensors.gizmo import GizmoSensor

from .conftest import MINIDELTA


def test_scripted_drag_through_the_engine(tmp_path):
    robot = load_raff(MINIDELTA).robots["minidelta"]
    kin = Kinematics(robot)
    engine = Engine(kin, rate=500.0)  # ticked by hand: no thread, deterministic
    gizmo = GizmoSensor(1, translation=3, rotation=0)
    engine.attach(30, gizmo, translation=3, rotation=0)
    clock = iter(1000.0 + 0.002 * k for k in range(100_000))
    session = SessionRecorder(tmp_path, clock=lambda: next(clock))
    session.add_robot("minidelta", robot, path=MINIDELTA)
    path = session.start()
    session.event("enable", robot="minidelta")
    start = engine.poses()[30].copy()
    observed, stamps = [], []
    for k in range(150):
        T = start.copy()
        T[:3, 3] += [0.0004 * min(k, 100), 0.0, 0.0]  # drag 40 mm along x, then hold
        gizmo.push_matrix(T)
        session.on_reading("minidelta", "gizmo30", {"node": 30, "pose": T})
        engine.tick()
        stamp = 1000.0 + 0.002 * (2 * k + 3)  # the clock value on_step will take
        session.on_step("minidelta", engine.q, engine.last_result,
                        targets={30: (engine.target(30), "gizmo", 3, 0)})
        observed.append(engine.q.copy())
        stamps.append(stamp)
    session.event("stop", robot="minidelta")
    assert session.stop() == path
    assert "Last recording" in session.status_text()

    rec = open_recording(path)
    s = rec.series("minidelta")
    np.testing.assert_array_equal(s.position, np.array(observed))  # what the engine computed
    np.testing.assert_allclose(s.t, stamps, atol=1e-6)
    # velocities: finite differences of the recorded q over the recorded stamps
    np.testing.assert_allclose(s.velocity[1:], np.diff(s.position, axis=0) / np.diff(s.t)[:, None], rtol=1e-6, atol=1e-9)
    assert rec.counts["/minidelta/solver"] == 150
    # targets only when they changed: 100 drag steps + the first; holding adds none
    assert rec.counts["/minidelta/targets"] == 101
    assert [m["kind"] for _, m in rec.events] == ["record_start", "enable", "stop", "record_stop"]
    # the platform really followed the drag (within the solver's per-tick step bound)
    p = kin.forward(s.position[-1])[30][:3, 3]
    np.testing.assert_allclose(p, start[:3, 3] + [0.04, 0.0, 0.0], atol=1e-4)
