"""Time laws and trajectories against closed forms and finite differences."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cinegen_app.tasks.profile import LinePath, Segment, Trajectory, law_for, time_law


@pytest.mark.parametrize("vmax, amax", [(1.0, 2.0), (0.3, 5.0), (2.0, 0.5)])
def test_trapezoid_duration_is_the_closed_form(vmax, amax):
    law = time_law(vmax, amax)
    # D = 1: trapezoid T = D/v + v/a when v^2/a <= D, else triangle T = 2 sqrt(D/a)
    T = 1 / vmax + vmax / amax if vmax ** 2 / amax <= 1 else 2 * math.sqrt(1 / amax)
    assert law.duration == pytest.approx(T, rel=1e-12)
    s, sd, sdd = law(np.array([0.0, law.duration, law.duration + 1]))
    assert s.tolist() == [0.0, 1.0, 1.0] and sd.tolist() == [0.0, 0.0, 0.0]


def test_a_joint_move_is_synchronised_and_uses_the_limit_of_its_slowest_joint():
    vmax, amax = np.array([1.0, 0.5]), np.array([2.0, 2.0])
    path = LinePath([0.0, 0.0], [1.0, 2.0])  # joint 2 travels 2 at 0.5: it decides
    law = law_for(path, vmax, amax, 1.0, False, False)
    # joint 2: D = 2, v = 0.5, a = 2 -> T = 2/0.5 + 0.5/2
    assert law.duration == pytest.approx(4.25, rel=1e-12)
    traj = Trajectory([0.0, 0.0], [Segment(0, "a", "joint", path, law)], [], law.duration)
    t = np.arange(0, law.duration, 1e-3)
    q, qd, qdd = traj.sample(t)
    assert np.max(np.abs(qd[:, 1])) == pytest.approx(0.5, rel=1e-9)
    assert np.all(np.abs(qd) <= vmax * (1 + 1e-9)) and np.all(np.abs(qdd) <= amax * (1 + 1e-9))
    # finite differences of the sampled positions match the velocity field
    fd = np.diff(q, axis=0) / 1e-3
    assert np.max(np.abs(fd - 0.5 * (qd[1:] + qd[:-1]))) < 1e-3
    # the two joints stay proportional (one straight line in joint space)
    assert np.allclose(q[:, 1], 2 * q[:, 0])


def test_a_blend_keeps_velocity_continuous_and_within_limits():
    vmax, amax = np.array([1.0, 1.0]), np.array([2.0, 2.0])
    a, b = LinePath([0, 0], [1, 0]), LinePath([1, 0], [1, 1])
    la = law_for(a, vmax, amax, 1.0, False, True)
    lb = law_for(b, vmax, amax, 1.0, True, False)
    tb = max(la.t2, lb.t1)
    la = law_for(a, vmax, amax, 1.0, False, True, t2_min=tb)
    lb = law_for(b, vmax, amax, 1.0, True, False, t1_min=tb)
    sa = Segment(0, "a", "joint", a, la, 0.0, blended=True)
    sb = Segment(1, "b", "joint", b, lb, la.duration - tb)
    traj = Trajectory([0, 0], [sa, sb], [], sb.t1)
    dt = 1e-4
    t = np.arange(0, traj.duration + dt, dt)
    q, qd, qdd = traj.sample(t)
    assert np.all(np.abs(qd) <= vmax * (1 + 1e-9)) and np.all(np.abs(qdd) <= amax * (1 + 1e-9))
    assert np.max(np.abs(np.diff(qd, axis=0))) <= np.max(amax) * dt * (1 + 1e-6)  # no velocity jump
    speed = np.linalg.norm(qd, axis=1)
    mid = (t > sb.t0) & (t < sa.t1)
    assert mid.any() and speed[mid].min() > 0.1  # it does not stop at the corner
    assert np.allclose(q[-1], [1, 1]) and np.linalg.norm(q - [1, 0], axis=1).min() > 1e-3  # corner cut
    # the overlap is shorter than stopping there would be
    assert traj.duration < la.duration + law_for(b, vmax, amax, 1.0, False, False).duration
