"""Manipulability ellipsoid vs numpy's SVD; velocity scaling monotone and continuous."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cinegen_app.safety import MODES, manipulability_ellipsoid, scale_factor, scale_increment
from cinegen_app.safety.scaling import pass_through_damping


@settings(max_examples=100, deadline=None)
@given(st.integers(1, 9), st.integers(0, 2**31), st.sampled_from(["translation", "rotation"]))
def test_ellipsoid_axes_and_radii_are_the_svd(n, seed, part):
    J = np.random.default_rng(seed).normal(size=(6, n))
    e = manipulability_ellipsoid(J, part, length=0.2)
    block = J[:3] if part == "translation" else J[3:]
    s = np.linalg.svd(block, compute_uv=False)
    assert np.allclose(e.radii[:s.size], s) and np.allclose(e.radii[s.size:], 0.0)
    assert np.allclose(e.axes.T @ e.axes, np.eye(3), atol=1e-12) and np.linalg.det(e.axes) > 0
    # each axis is mapped from a joint direction of that length: |J^T u_i| = sigma_i
    for i in range(3):
        assert np.linalg.norm(block.T @ e.axes[:, i]) == pytest.approx(e.radii[i], abs=1e-12)
    assert max(e.display_radii) == pytest.approx(0.2) and min(e.display_radii) >= 0.05 * 0.2 - 1e-15
    # the display keeps the ratios above the floor
    big = e.radii > 0.05 * e.radii[0]
    assert np.allclose(e.display_radii[big] / 0.2, e.radii[big] / e.radii[0])


def test_ellipsoid_rejects_bad_input():
    with pytest.raises(ValueError, match="part"):
        manipulability_ellipsoid(np.eye(6), "both")
    with pytest.raises(ValueError, match="rotation part"):
        manipulability_ellipsoid(np.eye(3), "rotation")


@pytest.mark.parametrize("mode", MODES)
def test_scaling_is_monotone_and_continuous(mode):
    lower, hard = 0.05, 0.01
    sig = np.linspace(0.0, 0.08, 8001)
    f = np.array([scale_factor(s, lower, hard, mode) for s in sig])
    assert np.all(np.diff(f) >= -1e-15)  # monotone in sigma
    assert np.max(np.abs(np.diff(f))) <= 1.0 / (lower - hard) * (sig[1] - sig[0]) + 1e-12  # Lipschitz: continuous
    assert np.all(f[sig >= lower] == 1.0)
    if mode == "stop at the threshold":
        assert np.all(f[sig <= hard] == 0.0)
    elif mode == "slow down":
        assert np.all(f[sig <= hard] == pytest.approx(0.1))
    else:
        assert np.all(f == 1.0)


def test_only_the_singular_component_is_scaled():
    u = np.array([1.0, 0.0, 0.0])
    dx = np.array([0.3, 0.4, 0.0])
    out, f = scale_increment(dx, u, 0.03, 0.05, 0.01, "stop at the threshold")
    assert f == pytest.approx(0.5)
    assert np.allclose(out, [0.15, 0.4, 0.0])
    out, f = scale_increment(dx, u, 0.0, 0.05, 0.01, "stop at the threshold", approaching=False)
    assert f == 1.0 and np.allclose(out, dx)  # moving away is never slowed
    with pytest.raises(ValueError, match="mode"):
        scale_factor(0.1, 0.05, 0.01, "fast")


def test_pass_through_damping_grows_continuously():
    lam = [pass_through_damping(s, 0.05, 0.04) for s in np.linspace(0.0, 0.1, 101)]
    assert lam[0] == pytest.approx(0.04) and lam[-1] == 0.0
    assert np.all(np.diff(lam) <= 1e-15)


def test_stop_mode_rejects_steps_below_the_hard_threshold():
    from cinegen_app.safety.scaling import accept_step
    assert not accept_step(0.012, 0.009, 0.01, "stop at the threshold")
    assert accept_step(0.009, 0.0095, 0.01, "stop at the threshold")  # moving away
    assert accept_step(0.012, 0.009, 0.01, "slow down")
