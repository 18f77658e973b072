"""Time to singularity on a planar two-link arm driven toward its stretched configuration."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from cinegen_app.kinematics import Kinematics
from cinegen_app.kinematics.analysis import task_jacobian
from cinegen_app.raff.parser import load_raff, parse_raff
from cinegen_app.safety import predict_singularity

L1, L2 = 0.4, 0.3
TWO_LINK = f"""RAFF TwoLink
robot arm {{
  link 1 {{ pred 0 parameters {{ theta 0 r 0 }} type revolute }}
  link 2 {{ pred 1 parameters {{ d {L1 * 1000} theta 60 r 0 }} type revolute }}
  frame 3 {{ pred 2 parameters {{ d {L2 * 1000} }} }}
}}
"""


def _arm():
    kin = Kinematics(parse_raff(TWO_LINK).robots["arm"])
    return kin, (lambda q: kin.jacobian(q, 3)[:2])


def _sigma_min_closed_form(q2):
    F = L1 ** 2 + 2 * L2 ** 2 + 2 * L1 * L2 * math.cos(q2)
    D = L1 * L2 * abs(math.sin(q2))
    return math.sqrt((F - math.sqrt(F * F - 4 * D * D)) / 2)


def _time_closed_form(q2_0, v, threshold):
    """Radial drag at speed v: reach rho(q2) = sqrt(L1^2 + L2^2 + 2 L1 L2 cos q2) grows as
    rho0 + v t; sigma_min^4 - F sigma_min^2 + D^2 = 0 is a quadratic in c = cos q2."""
    s2 = threshold ** 2
    a = (L1 * L2) ** 2
    b = 2 * L1 * L2 * s2
    c = (L1 ** 2 + 2 * L2 ** 2) * s2 - s2 * s2 - a
    cos_star = (-b + math.sqrt(b * b - 4 * a * c)) / (2 * a)  # the root near the stretched arm
    rho = lambda cq: math.sqrt(L1 ** 2 + L2 ** 2 + 2 * L1 * L2 * cq)  # noqa: E731
    return (rho(cos_star) - rho(math.cos(q2_0))) / v, math.acos(cos_star)


def test_closed_form_sigma_matches_the_kinematics():
    kin, jac = _arm()
    for q2 in (0.2, 1.0, 2.5):
        assert np.linalg.svd(jac(np.array([0.3, q2])), compute_uv=False)[-1] == pytest.approx(
            _sigma_min_closed_form(q2), rel=1e-12)


@pytest.mark.parametrize("q2_0,v,threshold", [(math.radians(60), 0.1, 0.05), (math.radians(30), 0.05, 0.03),
                                              (math.radians(90), 0.2, 0.08)])
def test_time_to_stretched_singularity_matches_closed_form(q2_0, v, threshold):
    kin, jac = _arm()
    q = np.array([0.4, q2_0])
    p = kin.forward(q)[3][:2, 3]
    xdot = v * p / np.linalg.norm(p)  # straight outwards
    t_true, q2_star = _time_closed_form(q2_0, v, threshold)
    assert _sigma_min_closed_form(q2_star) == pytest.approx(threshold, rel=1e-9)
    pred = predict_singularity(jac, q, xdot, threshold, horizon=2.0 * t_true, steps=40)
    assert pred.confirmed
    assert pred.time == pytest.approx(t_true, rel=0.10)
    assert pred.distance == pytest.approx(v * t_true, rel=0.10)
    assert pred.rate < 0.0 and pred.approaching
    # near the stretched arm the singular direction is the radial one, pointing along the drag
    assert abs(pred.direction @ (p / np.linalg.norm(p))) > 0.7
    assert pred.direction @ xdot > 0
    # the direction lowering sigma_min fastest is outwards too (the one velocity scaling slows)
    assert pred.approach_direction @ (p / np.linalg.norm(p)) > 0.7


def test_moving_inwards_is_not_approaching():
    kin, jac = _arm()
    q = np.array([0.0, math.radians(40)])
    p = kin.forward(q)[3][:2, 3]
    pred = predict_singularity(jac, q, -0.1 * p / np.linalg.norm(p), 0.05, horizon=0.5)
    assert pred.rate > 0.0 and math.isinf(pred.time) and not pred.confirmed


def test_at_the_singularity_time_is_zero():
    _, jac = _arm()
    pred = predict_singularity(jac, np.array([0.0, 0.01]), np.array([0.1, 0.0]), 0.05)
    assert pred.time == 0.0 and pred.sigma_min < 0.05


def test_parallel_robot_loop_constrained_jacobian_is_accepted():
    root = Path(__file__).resolve().parents[2] / "robots"
    robot = load_raff(root / "minidelta.raff").robots
    robot = next(iter(robot.values()))
    kin = Kinematics(robot)
    node = robot.sensor_constraints[0].node if robot.sensor_constraints else max(robot.frames)
    q = kin.home()
    jac = lambda x: task_jacobian(kin, x, node)[:3]  # noqa: E731
    pred = predict_singularity(jac, q, np.array([0.0, 0.0, -0.05]), 1e-4, horizon=0.2, steps=5)
    assert np.isfinite(pred.sigma_min) and pred.sigma_min > 0
    assert np.linalg.norm(pred.direction) == pytest.approx(1.0)
