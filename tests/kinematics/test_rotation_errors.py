"""Rotation-error kernels near their branch points: angles near pi and antipodal axes."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from cinegen_app.kinematics.kernels.rows import _axis_err, _log_rel
from cinegen_app.kinematics.transforms import axis_error, so3_log

ANGLES = [math.pi - 1e-3, math.pi - 1e-5, math.pi - 1e-7, math.pi - 1e-9, 1e-7, 0.3]


@pytest.mark.parametrize("angle", ANGLES)
def test_log_near_pi_matches_scipy(angle):
    """Truth: the rotation vector the rotation was built from (scipy builds the matrices), on both
    sides of the kernel's small-sine branch, with a random frame a."""
    rng = np.random.default_rng(int(angle * 1e6) % 1000)
    for _ in range(20):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        Ra = Rotation.random(random_state=rng.integers(1 << 30)).as_matrix()
        Rb = Rotation.from_rotvec(axis * angle).as_matrix() @ Ra
        w = np.empty(3)
        _log_rel(np.ascontiguousarray(Ra), np.ascontiguousarray(Rb), w)
        assert np.allclose(w, axis * angle, atol=1e-7)
        assert np.allclose(so3_log(Rb @ Ra.T), axis * angle, atol=1e-7)


@pytest.mark.parametrize("za", [(1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, -1.0), (0.6, 0.0, 0.8),
                                (0.48, -0.6, 0.64)])
def test_antipodal_axes(za):
    """Truth: a rotation by pi about an axis perpendicular to za turns za onto -za (scipy), and the
    kernel picks the same axis as the numpy reference (za x x, or za x y when za is along x)."""
    za = np.array(za)
    w = np.empty(3)
    _axis_err(za, -za, w)
    assert np.linalg.norm(w) == pytest.approx(math.pi)
    assert abs(w @ za) < 1e-12
    assert np.allclose(Rotation.from_rotvec(w).apply(za), -za, atol=1e-12)
    assert np.allclose(w, axis_error(za, -za), atol=1e-12)


def test_nearly_antipodal_axes_agree():
    """Truth: scipy: the shortest arc between two nearly opposite unit vectors turns one onto the
    other; kernel and reference agree on it."""
    rng = np.random.default_rng(5)
    for _ in range(50):
        za = rng.normal(size=3)
        za /= np.linalg.norm(za)
        zb = -za + rng.normal(size=3) * 1e-7
        zb /= np.linalg.norm(zb)
        w = np.empty(3)
        _axis_err(za, zb, w)
        assert np.allclose(Rotation.from_rotvec(w).apply(za), zb, atol=1e-9)
        assert np.allclose(w, axis_error(za, zb), atol=1e-9)
