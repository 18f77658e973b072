"""A parallel singularity ahead: the MiniDelta's platform driven down toward its arms in line, seen through
the loop-constrained task Jacobian (the display's `task_jacobian_base`)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from cinegen_app.kinematics import Kinematics, Solver
from cinegen_app.raff.parser import load_raff
from cinegen_app.safety import predict_singularity
from cinegen_app.safety.guard import task_jacobian_base
from cinegen_app.safety.lookahead import sigma_min

ROBOTS = Path(__file__).resolve().parents[2] / "robots"
PLATFORM, THRESHOLD = 30, 0.02


def test_predicted_distance_matches_where_the_platform_meets_the_threshold():
    kin = Kinematics(next(iter(load_raff(ROBOTS / "minidelta.raff").robots.values())))
    solver = Solver(kin)
    jac = lambda x: task_jacobian_base(kin, x, PLATFORM, 3)  # noqa: E731
    q = kin.home()
    T = kin.forward(q)[PLATFORM][:3, 3].copy()
    for _ in range(100):  # 50 mm down, tracked exactly
        T[2] -= 0.0005
        q = solver.solve(q, {PLATFORM: T.copy()}, avoid=False).q
    z0 = kin.forward(q)[PLATFORM][2, 3]
    pred = predict_singularity(jac, q, np.array([0.0, 0.0, -0.05]), THRESHOLD, horizon=3.0, steps=60,
                               damping=1e-4, correct=lambda x: solver.solve(x, {}, max_iterations=20,
                                                                            avoid=False).q)
    assert pred.confirmed and pred.approaching
    # the truth: keep solving the platform down (loops closed exactly) until sigma_min crosses
    crossed = None
    for _ in range(400):
        T[2] -= 0.0002
        res = solver.solve(q, {PLATFORM: T.copy()}, avoid=False)
        q = res.q
        if sigma_min(jac(q)) < THRESHOLD:
            crossed = z0 - kin.forward(q)[PLATFORM][2, 3]
            break
    assert crossed is not None
    assert abs(pred.distance - crossed) < 0.05 * crossed  # within 5 % of the distance travelled
    # the arrow: the singular direction is (nearly) vertical for the platform going down
    assert abs(pred.direction[2]) > 0.9
