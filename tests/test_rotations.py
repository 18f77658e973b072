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


# The hand-written conversions against scipy's Rotation (an independent implementation), on
# random rotations and on the special cases: identity, half turns (w = 0), angles near 0 and pi.

def _special_rotations():
    out = [np.eye(3), rx(math.pi), ry(math.pi), rz(math.pi), np.diag([1.0, -1.0, -1.0]),
           rodrigues(np.array([1.0, 1.0, 0.0]) / math.sqrt(2) * math.pi),
           rodrigues(np.array([-1.0, 2.0, 3.0]) / math.sqrt(14) * (math.pi - 1e-9)),
           rodrigues(np.array([0.3, -0.2, 0.1]) * 1e-9), rz(1e-12), rx(-1e-7)]
    return out


def _scipy_quat(R):
    from scipy.spatial.transform import Rotation
    return Rotation.from_matrix(R).as_quat(canonical=True, scalar_first=True)


rotvecs = st.lists(st.floats(-math.pi, math.pi), min_size=3, max_size=3).map(np.array)


@settings(max_examples=300, deadline=None)
@given(rotvecs)
def test_hand_written_conversions_match_scipy(rv):
    from scipy.spatial.transform import Rotation
    ref = Rotation.from_rotvec(rv)
    R = ref.as_matrix()
    np.testing.assert_allclose(rot.rotvec_to_matrix(rv), R, atol=1e-14)
    np.testing.assert_allclose(rot.matrix_to_quat_wxyz(R), ref.as_quat(canonical=True, scalar_first=True), atol=1e-14)
    np.testing.assert_allclose(rot.quat_wxyz_to_matrix(ref.as_quat(scalar_first=True)), R, atol=1e-14)
    # the rotation vector: the same rotation; equal to scipy's up to the sign flip at exactly pi
    got = rot.matrix_to_rotvec(R)
    np.testing.assert_allclose(rodrigues(got), R, atol=1e-12)
    if np.linalg.norm(rv) < math.pi - 1e-6:
        np.testing.assert_allclose(got, Rotation.from_matrix(R).as_rotvec(), atol=1e-12)


def test_special_rotations_match_scipy():
    Rs = np.stack(_special_rotations())
    for R in Rs:
        np.testing.assert_allclose(rot.matrix_to_quat_wxyz(R), _scipy_quat(R), atol=1e-15)
        np.testing.assert_allclose(rodrigues(rot.matrix_to_rotvec(R)), R, atol=1e-12)
        np.testing.assert_allclose(rot.rotvec_to_matrix(rot.matrix_to_rotvec(R)), R, atol=1e-12)
    # near zero the rotation vector keeps its relative precision (the series branch)
    small = np.array([0.3, -0.2, 0.1]) * 1e-9
    np.testing.assert_allclose(rot.matrix_to_rotvec(rodrigues(small)), small, rtol=1e-6, atol=0)
    np.testing.assert_allclose(rot.rotvec_to_matrix(small), rodrigues(small), atol=1e-16)


@pytest.mark.parametrize("n", [1, 5, 23, 24, 200])
def test_batch_quaternions_match_scipy_on_both_paths(n):
    """Below 24 matrices the batch takes the scalar form, from 24 on numpy's (both scipy's)."""
    from scipy.spatial.transform import Rotation
    Rs = Rotation.random(n, random_state=n).as_matrix()
    special = np.stack(_special_rotations())
    Rs[:min(n, len(special))] = special[:min(n, len(special))]
    np.testing.assert_allclose(rot.quats_wxyz(Rs), _scipy_quat(Rs), atol=1e-15)


def test_non_matrices_are_refused():
    with pytest.raises(ValueError):
        rot.matrix_to_quat_wxyz(np.zeros((2, 3)))
    with pytest.raises(ValueError):
        rot.quats_wxyz(np.zeros((2, 4, 4)))
    with pytest.raises(ValueError):
        rot.quat_wxyz_to_matrix([1.0, 0.0, 0.0])
