"""cinegen_app.rotations against closed forms: elementary rotations, Rodrigues' formula, round trips."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cinegen_app import rotations as rot


def rz(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def rx(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0, 0], [0, c, -s], [0, s, c]])


def ry(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s], [0, 1.0, 0], [-s, 0, c]])


def rodrigues(rv):
    a = np.linalg.norm(rv)
    if a == 0:
        return np.eye(3)
    k = rv / a
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + math.sin(a) * K + (1 - math.cos(a)) * K @ K


def test_quaternion_of_half_angle_closed_form():
    """A rotation of a about z is the quaternion (cos a/2, 0, 0, sin a/2)."""
    a = 0.7
    np.testing.assert_allclose(rot.quat_wxyz_to_matrix([math.cos(a / 2), 0, 0, math.sin(a / 2)]), rz(a), atol=1e-15)
    np.testing.assert_allclose(rot.matrix_to_quat_wxyz(rz(a)), [math.cos(a / 2), 0, 0, math.sin(a / 2)], atol=1e-15)


def test_quaternion_sign_is_canonical_near_pi():
    """At angle pi the quaternion is (0, axis): w >= 0 holds and the matrix is recovered."""
    q = rot.matrix_to_quat_wxyz(rx(math.pi))
    assert q[0] >= 0
    np.testing.assert_allclose(rot.quat_wxyz_to_matrix(q), rx(math.pi), atol=1e-12)


@pytest.mark.parametrize("bad", [[0, 0, 0, 0], [math.nan, 0, 0, 1]])
def test_bad_quaternion_is_refused(bad):
    with pytest.raises(ValueError):
        rot.quat_wxyz_to_matrix(bad)


vec = st.lists(st.floats(-3.0, 3.0), min_size=3, max_size=3)


@settings(max_examples=200, deadline=None)
@given(vec)
def test_rotvec_matches_rodrigues(rv):
    rv = np.array(rv)
    np.testing.assert_allclose(rot.rotvec_to_matrix(rv), rodrigues(rv), atol=1e-12)
    if 1e-6 < np.linalg.norm(rv) < math.pi - 1e-6:
        np.testing.assert_allclose(rot.matrix_to_rotvec(rodrigues(rv)), rv, atol=1e-9)


@settings(max_examples=200, deadline=None)
@given(vec)
def test_rpy_is_fixed_axis_xyz(rpy):
    """URDF rpy: R = Rz(yaw) Ry(pitch) Rx(roll)."""
    r, p, y = rpy
    expected = rz(y) @ ry(p) @ rx(r)
    np.testing.assert_allclose(rot.rpy_to_matrix(rpy), expected, atol=1e-12)
    np.testing.assert_allclose(rot.rpy_to_matrix(rot.matrix_to_rpy(expected)), expected, atol=1e-9)


def test_batch_quaternions_equal_single():
    Rs = np.stack([rz(0.1), rx(3.0), ry(-2.0) @ rz(1.0), np.eye(3)])
    qs = rot.quats_wxyz(Rs)
    for R, q in zip(Rs, qs):
        np.testing.assert_allclose(q, rot.matrix_to_quat_wxyz(R), atol=1e-15)
    assert rot.quats_wxyz(np.empty((0, 3, 3))).shape == (0, 4)


def test_look_at_points_minus_z_at_the_target():
    R = rot.look_at([1.0, 2.0, 3.0], [0.0, 0.0, 0.0])
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    forward = -R[:, 2]
    np.testing.assert_allclose(forward, -np.array([1.0, 2, 3]) / math.sqrt(14), atol=1e-12)
    assert R[2, 1] > 0  # camera y has an upward component
