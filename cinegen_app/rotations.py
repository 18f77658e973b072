"""Rotation conversions for all Python-side code (quaternions, rotation vectors, look-at), backed by scipy."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

# Quaternions are (w, x, y, z) everywhere in CINEGEN (viser's order); scipy uses (x, y, z, w)
# with scalar_first=False by default, so the conversions below name the order explicitly.


def quat_wxyz_to_matrix(wxyz) -> np.ndarray:
    """3x3 rotation of a quaternion (w, x, y, z); normalised first. Raises ValueError on a zero
    or non-finite quaternion (callers validate client input before calling)."""
    q = np.asarray(wxyz, dtype=float)
    if not np.all(np.isfinite(q)) or not np.linalg.norm(q) > 0.0:
        raise ValueError(f"not a rotation quaternion: {q.tolist()}")
    return Rotation.from_quat(q, scalar_first=True).as_matrix()


def matrix_to_quat_wxyz(R) -> np.ndarray:
    """Unit quaternion (w, x, y, z) with w >= 0 of a 3x3 rotation matrix."""
    q = Rotation.from_matrix(np.asarray(R, dtype=float)).as_quat(canonical=True, scalar_first=True)
    return q


def quats_wxyz(R) -> np.ndarray:
    """Unit quaternions (n, 4) (w, x, y, z, w >= 0) of a stack of rotation matrices (n, 3, 3)."""
    R = np.asarray(R, dtype=float)
    if R.shape[0] == 0:
        return np.empty((0, 4))
    return Rotation.from_matrix(R).as_quat(canonical=True, scalar_first=True)


def rotvec_to_matrix(rv) -> np.ndarray:
    """3x3 rotation of a rotation vector (axis * angle, rad)."""
    return Rotation.from_rotvec(np.asarray(rv, dtype=float)).as_matrix()


def matrix_to_rotvec(R) -> np.ndarray:
    """Rotation vector (axis * angle, angle in [0, pi]) of a 3x3 rotation matrix."""
    return Rotation.from_matrix(np.asarray(R, dtype=float)).as_rotvec()


def rpy_to_matrix(rpy) -> np.ndarray:
    """3x3 rotation of URDF-style fixed-axis roll, pitch, yaw (rad): Rz(yaw) Ry(pitch) Rx(roll)."""
    return Rotation.from_euler("xyz", np.asarray(rpy, dtype=float)).as_matrix()


def matrix_to_rpy(R) -> np.ndarray:
    """Roll, pitch, yaw (rad) of a 3x3 rotation, inverse of `rpy_to_matrix`."""
    import warnings

    with warnings.catch_warnings():  # gimbal lock: scipy warns and sets the third angle to zero
        warnings.simplefilter("ignore", UserWarning)
        return Rotation.from_matrix(np.asarray(R, dtype=float)).as_euler("xyz")


def look_at(position, target, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """base_R_camera (OpenGL axes: x right, y up, z toward the viewer) of a camera at
    `position` looking at `target` with `up` up (a fallback up when they are parallel)."""
    z = np.asarray(position, dtype=float) - np.asarray(target, dtype=float)
    z /= np.linalg.norm(z)
    x = np.cross(np.asarray(up, dtype=float), z)
    if np.linalg.norm(x) < 1e-9:
        x = np.cross([0.0, 1.0, 0.0], z)
    x /= np.linalg.norm(x)
    return np.stack([x, np.cross(z, x), z], axis=1)
