"""Rotation conversions for all Python-side code (quaternions, rotation vectors, look-at)."""

from __future__ import annotations

import math

import numpy as np

# Quaternions are (w, x, y, z) everywhere in CINEGEN (viser's order); scipy uses (x, y, z, w)
# with scalar_first=False by default, so the conversions below name the order explicitly.
#
# Written by hand: the four conversions on the live path (quaternion <-> matrix, rotation vector
# <-> matrix). scipy's Rotation costs 90-150 us per single rotation here (scipy 1.17: the cost is
# its per-call set-up, held under the interpreter lock), and the publisher, the gizmo callbacks
# and the engine's guard call them for every link at display rate, beside a 500 Hz engine thread.
# The scalar forms below take a few microseconds; tests/test_rotations.py checks them against
# scipy. The rest (Euler angles) stays scipy's.


def quat_wxyz_to_matrix(wxyz) -> np.ndarray:
    """3x3 rotation of a quaternion (w, x, y, z); normalised first. Raises ValueError on a zero
    or non-finite quaternion (callers validate client input before calling)."""
    try:
        w, x, y, z = (float(v) for v in (wxyz.tolist() if isinstance(wxyz, np.ndarray) else wxyz))
    except (TypeError, ValueError):
        raise ValueError(f"not a rotation quaternion: {np.asarray(wxyz).tolist()}") from None
    n2 = w * w + x * x + y * y + z * z
    if not (math.isfinite(n2) and n2 > 0.0):
        raise ValueError(f"not a rotation quaternion: {[w, x, y, z]}")
    s = 2.0 / n2
    xx, yy, zz = x * x * s, y * y * s, z * z * s
    xy, xz, yz = x * y * s, x * z * s, y * z * s
    wx, wy, wz = w * x * s, w * y * s, w * z * s
    return np.array([[1.0 - yy - zz, xy - wz, xz + wy],
                     [xy + wz, 1.0 - xx - zz, yz - wx],
                     [xz - wy, yz + wx, 1.0 - xx - yy]])


def _quat_of(r) -> tuple[float, float, float, float]:
    """(w, x, y, z), unit, w >= 0 (scipy's canonical sign), of a rotation given as 3x3 nested
    lists: Shepperd's method, from the largest of w, x, y, z (no cancellation near pi)."""
    (m00, m01, m02), (m10, m11, m12), (m20, m21, m22) = r
    tr = m00 + m11 + m22
    k = max(tr, m00, m11, m22)
    if k == tr:
        w = math.sqrt(max(1.0 + tr, 0.0))
        f = 1.0 / (w + w) if w > 0.0 else 0.0
        q = (0.5 * w, (m21 - m12) * f, (m02 - m20) * f, (m10 - m01) * f)
    elif k == m00:
        x = math.sqrt(max(1.0 + m00 - m11 - m22, 0.0))
        f = 1.0 / (x + x)
        q = ((m21 - m12) * f, 0.5 * x, (m01 + m10) * f, (m02 + m20) * f)
    elif k == m11:
        y = math.sqrt(max(1.0 + m11 - m00 - m22, 0.0))
        f = 1.0 / (y + y)
        q = ((m02 - m20) * f, (m01 + m10) * f, 0.5 * y, (m12 + m21) * f)
    else:
        z = math.sqrt(max(1.0 + m22 - m00 - m11, 0.0))
        f = 1.0 / (z + z)
        q = ((m10 - m01) * f, (m02 + m20) * f, (m12 + m21) * f, 0.5 * z)
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    if not n > 0.0:
        raise ValueError(f"not a rotation matrix: {r}")
    w, x, y, z = (v / n for v in q)
    # scipy's canonical form: w >= 0; at w == 0 the first non-zero of x, y, z is positive
    if w < 0.0 or (w == 0.0 and (x < 0.0 or (x == 0.0 and (y < 0.0 or (y == 0.0 and z < 0.0))))):
        w, x, y, z = -w, -x, -y, -z
    return w, x, y, z


def _rows3(R) -> list:
    a = R if isinstance(R, np.ndarray) else np.asarray(R, dtype=float)
    if a.shape != (3, 3):
        raise ValueError(f"a rotation matrix has shape (3, 3), not {a.shape}")
    return a.tolist()


def matrix_to_quat_wxyz(R) -> np.ndarray:
    """Unit quaternion (w, x, y, z) with w >= 0 of a 3x3 rotation matrix."""
    return np.array(_quat_of(_rows3(R)))


def quats_wxyz(R) -> np.ndarray:
    """Unit quaternions (n, 4) (w, x, y, z, w >= 0) of a stack of rotation matrices (n, 3, 3)."""
    R = np.asarray(R, dtype=float)
    if R.ndim != 3 or R.shape[1:] != (3, 3):
        raise ValueError(f"a stack of rotation matrices has shape (n, 3, 3), not {R.shape}")
    if R.shape[0] < 24:  # the scalar form is faster below ~24 matrices (numpy's per-call cost)
        return np.array([_quat_of(r) for r in R.tolist()]).reshape(-1, 4)
    # Shepperd's method on the whole stack: each matrix from its largest of w, x, y, z
    n = R.shape[0]
    m00, m11, m22 = R[:, 0, 0], R[:, 1, 1], R[:, 2, 2]
    d = np.column_stack((m00 + m11 + m22, m00, m11, m22))
    k = np.argmax(d, axis=1)
    big = 0.5 * np.sqrt(np.maximum(1.0 + 2.0 * d[np.arange(n), k] - d[:, 0], 0.0))
    f = 0.25 / big
    v = np.column_stack((big, (R[:, 2, 1] - R[:, 1, 2]) * f, (R[:, 0, 2] - R[:, 2, 0]) * f,
                         (R[:, 1, 0] - R[:, 0, 1]) * f, (R[:, 0, 1] + R[:, 1, 0]) * f,
                         (R[:, 0, 2] + R[:, 2, 0]) * f, (R[:, 1, 2] + R[:, 2, 1]) * f))
    q = np.take_along_axis(v, _SHEPPERD[k], axis=1)
    q /= np.sqrt(np.einsum("ij,ij->i", q, q))[:, None]
    # scipy's canonical sign: w >= 0; at w == 0 the first non-zero of x, y, z is positive
    nz = q != 0.0
    first = q[np.arange(n), np.argmax(nz, axis=1)]
    q[first < 0.0] *= -1.0
    return q


#: Per largest component (w, x, y, z): where (w, x, y, z) are in quats_wxyz's column stack
#: (the largest, then the antisymmetric and the symmetric off-diagonal parts).
_SHEPPERD = np.array([[0, 1, 2, 3], [1, 0, 4, 5], [2, 4, 0, 6], [3, 5, 6, 0]])


def rotvec_to_matrix(rv) -> np.ndarray:
    """3x3 rotation of a rotation vector (axis * angle, rad): Rodrigues' formula."""
    x, y, z = (float(v) for v in (rv.tolist() if isinstance(rv, np.ndarray) else rv))
    t2 = x * x + y * y + z * z
    if t2 < 1e-12:  # series of sin t / t and (1 - cos t) / t^2 (error below 1e-25)
        a, b = 1.0 - t2 / 6.0, 0.5 - t2 / 24.0
    else:
        t = math.sqrt(t2)
        a, b = math.sin(t) / t, (1.0 - math.cos(t)) / t2
    xx, yy, zz, xy, xz, yz = b * x * x, b * y * y, b * z * z, b * x * y, b * x * z, b * y * z
    return np.array([[1.0 - yy - zz, xy - a * z, xz + a * y],
                     [xy + a * z, 1.0 - xx - zz, yz - a * x],
                     [xz - a * y, yz + a * x, 1.0 - xx - yy]])


def matrix_to_rotvec(R) -> np.ndarray:
    """Rotation vector (axis * angle, angle in [0, pi]) of a 3x3 rotation matrix."""
    w, x, y, z = _quat_of(_rows3(R))
    s = math.sqrt(x * x + y * y + z * z)
    if s < 1e-8:  # angle ~ 2 s / w: the series of 2 atan2(s, w) / s (w ~ 1 here)
        f = 2.0 / w * (1.0 - s * s / (3.0 * w * w))
    else:
        f = 2.0 * math.atan2(s, w) / s
    return np.array([x * f, y * f, z * f])


def rpy_to_matrix(rpy) -> np.ndarray:
    """3x3 rotation of URDF-style fixed-axis roll, pitch, yaw (rad): Rz(yaw) Ry(pitch) Rx(roll)."""
    from scipy.spatial.transform import Rotation  # when first asked: an engine process never needs scipy

    return Rotation.from_euler("xyz", np.asarray(rpy, dtype=float)).as_matrix()


def matrix_to_rpy(R) -> np.ndarray:
    """Roll, pitch, yaw (rad) of a 3x3 rotation, inverse of `rpy_to_matrix`."""
    import warnings

    from scipy.spatial.transform import Rotation  # when first asked: an engine process never needs scipy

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
