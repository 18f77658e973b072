"""Puma 560 dragged toward its wrist singularity (q5 -> 0): warned ahead, joints stay bounded."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from cinegen_app.kinematics import Kinematics
from cinegen_app.raff.parser import load_raff
from cinegen_app.safety import predict_singularity, scale_increment
from cinegen_app.safety.scaling import accept_step
from cinegen_app.safety.lookahead import damped_pinv_apply, sigma_min

ROBOTS = Path(__file__).resolve().parents[2] / "robots"
THRESHOLD = 0.02  # the solver's default singular threshold
LOWER = 0.1


def test_wrist_singularity_is_announced_before_it_happens_and_joints_stay_bounded():
    kin = Kinematics(load_raff(ROBOTS / "puma560.raff").robots["puma560"])
    jac = lambda q: kin.jacobian(q, 6)  # noqa: E731  full pose at the wrist centre frame
    q = kin.home()
    # a drag (angular velocity, rad/s) that, at home, turns joint 5 towards 0 at 0.5 rad/s
    J0 = jac(q)
    xdot = J0 @ np.eye(kin.n)[kin.joint_index[5]] * -0.5
    dt = 0.01
    warned_at = None
    crossed_at = None
    top_speed = 0.0
    for k in range(400):
        t = k * dt
        J = jac(q)
        s = sigma_min(J)
        if s < THRESHOLD and crossed_at is None:
            crossed_at = t
        pred = predict_singularity(jac, q, xdot, THRESHOLD, horizon=1.0, steps=20, damping=0.05)
        if warned_at is None and pred.time < 0.5:
            warned_at = t
        # "stop at the threshold" on the singular component of the increment
        dx, _ = scale_increment(xdot * dt, pred.approach_direction, s, LOWER, THRESHOLD,
                                "stop at the threshold", approaching=pred.approaching)
        dq = damped_pinv_apply(J, dx, 0.05)
        top_speed = max(top_speed, float(np.max(np.abs(dq))) / dt)
        if accept_step(s, sigma_min(jac(q + dq)), THRESHOLD, "stop at the threshold"):
            q = q + dq
    assert warned_at is not None
    # the scaled drag stops at the hard threshold
    assert crossed_at is None
    assert sigma_min(jac(q)) > THRESHOLD
    assert top_speed < 2.0  # rad/s: no joint whips
    # unscaled, the same drag does cross, and the warning came well before that time
    q = kin.home()
    for k in range(400):
        q = q + damped_pinv_apply(jac(q), xdot * dt, 0.05)
        if sigma_min(jac(q)) < THRESHOLD:
            crossed_at = k * dt
            break
    assert crossed_at is not None and crossed_at - warned_at > 0.3
    assert abs(math.degrees(q[kin.joint_index[5]])) < 15.0  # it is the wrist singularity
