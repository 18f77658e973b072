"""GizmoSensor: client poses validated before they reach the engine.

Truths: the quaternion -> matrix formula checked against scipy's Rotation; the rejection rules
of docs/app.md (non-finite, |p| > 1e3 m, zero or non-finite quaternion)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from cinegen_app.sensors.gizmo import GizmoSensor, matrix_to_quat_wxyz, validate_pose


def test_valid_pose_is_pushed_as_a_4x4():
    """Truth: scipy Rotation.from_quat (xyzw order) for the rotation; the quaternion is
    normalised first (a non-unit quaternion from a client is accepted)."""
    s = GizmoSensor(1)
    wxyz = np.array([0.9, 0.1, -0.3, 0.2]) * 2.0
    assert s.push_pose([0.1, 0.2, 0.3], wxyz)
    r = s.read()
    expected = Rotation.from_quat([wxyz[1], wxyz[2], wxyz[3], wxyz[0]]).as_matrix()
    np.testing.assert_allclose(r.pose[:3, :3], expected, atol=1e-12)
    np.testing.assert_allclose(r.pose[:3, 3], [0.1, 0.2, 0.3])
    assert s.read() is None  # drained
    assert (s.accepted, s.rejected) == (1, 0)


@pytest.mark.parametrize("pos,quat", [
    ([np.nan, 0, 0], [1, 0, 0, 0]),
    ([0, np.inf, 0], [1, 0, 0, 0]),
    ([1e30, 0, 0], [1, 0, 0, 0]),
    ([0, 0, 1001.0], [1, 0, 0, 0]),
    ([0, 0, 0], [0, 0, 0, 0]),
    ([0, 0, 0], [np.nan, 0, 0, 0]),
    ([0, 0, 0], [1e-9, 0, 0, 0]),
    ([0, 0], [1, 0, 0, 0]),
    ("abc", [1, 0, 0, 0]),
    ([0, 0, 0], None),
])
def test_bad_poses_are_rejected_and_counted(pos, quat):
    """Truth: the documented rejection rules; a rejected pose leaves the mailbox empty."""
    s = GizmoSensor(1)
    assert validate_pose(pos, quat) is None
    assert not s.push_pose(pos, quat)
    assert s.read() is None
    assert s.rejected == 1


def test_matrix_to_quat_round_trip():
    """Truth: scipy Rotation for random rotations (sign convention w >= 0)."""
    rng = np.random.default_rng(3)
    for R in Rotation.random(50, random_state=rng):
        q = matrix_to_quat_wxyz(R.as_matrix())
        x, y, z, w = R.as_quat()
        ref = np.array([w, x, y, z]) * (1 if w >= 0 else -1)
        np.testing.assert_allclose(q, ref, atol=1e-9)


def test_rezero_event():
    """Truth: sensors/base.py merges events into the next reading."""
    s = GizmoSensor(1)
    s.rezero()
    assert s.read().events == ("rezero",)
