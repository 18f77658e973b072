"""The Khalil–Kleinfinger link transform and small SE(3) helpers (numpy, readable).

For node j with antecedent i = pred(j):

    i_T_j = Rz(gamma) · Tz(epsilon) · Rx(alpha) · Tx(d) · Rz(theta) · Tz(r)

Everything is SI (m, rad). Poses are 4x4 homogeneous matrices named
``a_T_b`` (maps coordinates in frame b to frame a). Rotation errors are
rotation vectors (axis times angle, rad) in the base frame.

These functions are the readable reference; the solver's hot path uses the
compiled kernels in `kernels/`, which the tests compare against this file. Rotation
conversions come from scipy.
"""

from __future__ import annotations

import math

import numpy as np


__all__ = [
    "rot_x", "rot_z", "trans_x", "trans_z", "kk_transform", "kk_transform_batch",
    "inverse", "so3_log", "so3_exp", "pose_error", "axis_error", "kk_from_axis",
    "nearest_rotation",
]


def rot_x(angle: float) -> np.ndarray:
    """4x4 rotation about x by `angle` (rad)."""
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[1.0, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1]])


def rot_z(angle: float) -> np.ndarray:
    """4x4 rotation about z by `angle` (rad)."""
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1.0, 0], [0, 0, 0, 1]])


def trans_x(dist: float) -> np.ndarray:
    """4x4 translation along x by `dist` (m)."""
    t = np.eye(4)
    t[0, 3] = dist
    return t


def trans_z(dist: float) -> np.ndarray:
    """4x4 translation along z by `dist` (m)."""
    t = np.eye(4)
    t[2, 3] = dist
    return t


def kk_transform(gamma: float, epsilon: float, alpha: float, d: float, theta: float, r: float) -> np.ndarray:
    """pred_T_j = Rz(gamma) Tz(epsilon) Rx(alpha) Tx(d) Rz(theta) Tz(r), written as the product."""
    return rot_z(gamma) @ trans_z(epsilon) @ rot_x(alpha) @ trans_x(d) @ rot_z(theta) @ trans_z(r)


def kk_transform_batch(gamma, epsilon, alpha, d, theta, r) -> np.ndarray:
    """Vectorised `kk_transform`: broadcastable arrays in, (..., 4, 4) out (closed-form entries)."""
    gamma, epsilon, alpha, d, theta, r = np.broadcast_arrays(
        *(np.asarray(x, dtype=float) for x in (gamma, epsilon, alpha, d, theta, r)))
    cg, sg = np.cos(gamma), np.sin(gamma)
    ca, sa = np.cos(alpha), np.sin(alpha)
    ct, st = np.cos(theta), np.sin(theta)
    out = np.zeros(gamma.shape + (4, 4))
    # Rz(g) Rx(a) Rz(t), and the translation Rz(g)[0,0,eps] + Rz(g)Rx(a)[d,0,0] + R[0,0,r]
    out[..., 0, 0] = cg * ct - sg * ca * st
    out[..., 0, 1] = -cg * st - sg * ca * ct
    out[..., 0, 2] = sg * sa
    out[..., 1, 0] = sg * ct + cg * ca * st
    out[..., 1, 1] = -sg * st + cg * ca * ct
    out[..., 1, 2] = -cg * sa
    out[..., 2, 0] = sa * st
    out[..., 2, 1] = sa * ct
    out[..., 2, 2] = ca
    out[..., 0, 3] = d * cg + r * sg * sa
    out[..., 1, 3] = d * sg - r * cg * sa
    out[..., 2, 3] = epsilon + r * ca
    out[..., 3, 3] = 1.0
    return out


def inverse(a_T_b: np.ndarray) -> np.ndarray:
    """b_T_a for a rigid transform a_T_b."""
    R = a_T_b[:3, :3]
    out = np.eye(4)
    out[:3, :3] = R.T
    out[:3, 3] = -R.T @ a_T_b[:3, 3]
    return out


def so3_exp(omega) -> np.ndarray:
    """3x3 rotation for a rotation vector (scipy: this file is the reference the kernels and the
    hand-written `rotations.rotvec_to_matrix` are tested against)."""
    from scipy.spatial.transform import Rotation  # when first asked (the engine process never does)

    return Rotation.from_rotvec(np.asarray(omega, dtype=float)).as_matrix()


def so3_log(R: np.ndarray) -> np.ndarray:
    """Rotation vector (axis * angle, angle in [0, pi]) of a 3x3 rotation (scipy); the compiled
    kernels' hand-written scalar version (`kernels.rows._log_rel`) and `rotations.matrix_to_rotvec`
    are tested against it near 0 and pi."""
    from scipy.spatial.transform import Rotation  # when first asked (the engine process never does)

    return Rotation.from_matrix(np.asarray(R, dtype=float)).as_rotvec()


def pose_error(base_T_current: np.ndarray, base_T_target: np.ndarray) -> np.ndarray:
    """6-vector [p_target - p_current (m); rotation vector of R_target R_current^T (rad)], base frame."""
    e = np.empty(6)
    e[:3] = base_T_target[:3, 3] - base_T_current[:3, 3]
    e[3:] = so3_log(base_T_target[:3, :3] @ base_T_current[:3, :3].T)
    return e


def axis_error(z_from, z_to) -> np.ndarray:
    """Rotation vector (base frame) that turns unit vector `z_from` onto `z_to` by the shortest arc."""
    z_from = np.asarray(z_from, dtype=float)
    z_to = np.asarray(z_to, dtype=float)
    cr = np.cross(z_from, z_to)
    s = float(np.linalg.norm(cr))
    c = float(z_from @ z_to)
    angle = math.atan2(s, c)
    if s > 1e-12:
        return cr * (angle / s)
    if c > 0:
        return cr
    # opposite: any axis perpendicular to z_from
    perp = np.cross(z_from, [1.0, 0, 0])
    if np.linalg.norm(perp) < 1e-6:
        perp = np.cross(z_from, [0, 1.0, 0])
    return perp / np.linalg.norm(perp) * math.pi


def nearest_rotation(M) -> np.ndarray:
    """The rotation matrix closest (Frobenius) to a 3x3 matrix."""
    U, _, Vt = np.linalg.svd(np.asarray(M, dtype=float))
    R = U @ Vt
    if np.linalg.det(R) < 0:
        U[:, -1] *= -1
        R = U @ Vt
    return R


def kk_from_axis(base_T_pred: np.ndarray, point, direction, tol: float = 1e-12):
    """Kleinfinger parameters (gamma, epsilon, alpha, d) putting a new z axis on a given line.

    `point` and `direction` give the joint axis line in base coordinates; `base_T_pred` is the
    antecedent frame. The returned parameters, with theta = r = 0, make frame j's z axis lie on the
    line with its origin at the foot of the common perpendicular (x_j along that perpendicular).
    Handy to build robots from geometry (tests, generators).
    """
    pred_T_base = inverse(np.asarray(base_T_pred, dtype=float))
    p = pred_T_base[:3, :3] @ np.asarray(point, dtype=float) + pred_T_base[:3, 3]
    u = pred_T_base[:3, :3] @ np.asarray(direction, dtype=float)
    u = u / np.linalg.norm(u)
    z = np.array([0.0, 0.0, 1.0])
    n = np.cross(z, u)
    if np.linalg.norm(n) < 1e-9:  # parallel to z_pred
        pxy = p[:2]
        dist = float(np.linalg.norm(pxy))
        gamma = math.atan2(pxy[1], pxy[0]) if dist > tol else 0.0
        alpha = 0.0 if u[2] > 0 else math.pi
        return gamma, 0.0, alpha, dist
    n /= np.linalg.norm(n)
    # closest points: (0,0,eps) on z and p + s u on the line; their difference is along n
    # solve [z, -u, n] [eps, s, dd] = p
    A = np.column_stack([z, -u, -n])
    eps, s, dd = np.linalg.solve(A, p)
    # dd: p + s u - eps z = -dd n  => the perpendicular from z to the line is along -dd n
    xdir = n if -dd >= 0 else -n
    dist = abs(dd)
    if dist < tol:
        xdir = n
        dist = 0.0
    gamma = math.atan2(xdir[1], xdir[0])
    # alpha: angle about xdir from z to u
    alpha = math.atan2(float(np.cross(z, u) @ xdir), float(z @ u))
    return gamma, float(eps), alpha, dist
