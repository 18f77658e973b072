"""The four-arm cell (robots/fourarm.raff): four robots in one file, each the library's RV-M1.

Truth: robots/rv-m1.raff, loaded separately: every arm has its joints, limits, home and forward
kinematics (random configurations), and its own gizmo sensor on its flange."""

from __future__ import annotations

from pathlib import Path

import numpy as np

import cinegen_app
from cinegen_app.kinematics import Kinematics

ROBOTS = Path(__file__).resolve().parents[2] / "robots"


def test_four_rv_m1_arms_each_with_its_own_gizmo():
    doc = cinegen_app.load_raff(ROBOTS / "fourarm.raff")
    assert not doc.warnings, doc.warnings
    ref = Kinematics(next(iter(cinegen_app.load_raff(ROBOTS / "rv-m1.raff").robots.values())))
    assert sorted(doc.robots) == ["arm1", "arm2", "arm3", "arm4"]
    sensors_used = set()
    rng = np.random.default_rng(0)
    for robot in doc.robots.values():
        kin = Kinematics(robot)
        assert kin.joints == ref.joints
        assert np.array_equal(kin.limits, ref.limits) and np.allclose(kin.home(), ref.home())
        for _ in range(5):
            q = rng.uniform(ref.limits[:, 0], ref.limits[:, 1])
            a, b = kin.forward(q), ref.forward(q)
            assert all(np.allclose(a[n], b[n], atol=1e-12) for n in b)
        (sc,) = robot.sensor_constraints
        assert sc.node == 6
        own = [s for s in sc.sensors if s != 0]
        assert len(own) == 1 and doc.sensors[own[0]].device == "gizmo"
        sensors_used.add(own[0])
    assert len(sensors_used) == 4
