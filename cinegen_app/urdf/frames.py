"""Exact Kleinfinger parameters of rigid transforms and joint axes (URDF origins → CINEGEN nodes).

A node's transform is  pred_T_node = Rz(gamma) Tz(epsilon) Rx(alpha) Tx(d) Rz(theta) Tz(r).
The first four parameters put the node's z axis on any line of the antecedent frame (x along
the common perpendicular of the two z axes, which must meet the antecedent's z axis); theta
and r then place the frame on that line. So any rigid transform is one node, and a joint about
(or along) any line is one node whose joint variable is exactly theta (or r).

Where the two z axes are almost but not exactly parallel, the common perpendicular lies far
away and its parameters lose digits (|epsilon|, |r| ~ |p| / sin(angle)); such a transform is
split in two: a pure rotation taking z onto the new axis direction, then a parallel-axis
transform, both well conditioned. Written by hand: no library decomposes into this convention.
"""

from __future__ import annotations

import math

import numpy as np

from ..kinematics.transforms import inverse, kk_transform

__all__ = ["KKParams", "line_params", "transform_params", "joint_params", "IDENTITY_TOL"]

KKParams = tuple[float, float, float, float, float, float]  # gamma epsilon alpha d theta r

#: Below this sine the two z axes count as parallel (the angle error is under 1e-15 rad).
PARALLEL_SIN = 1e-15
#: Between PARALLEL_SIN and this sine a transform is split in two (see the module docstring).
ILL_CONDITIONED_SIN = 0.1  # about 5.7 deg; the error grows like |p| eps / sin^2
#: A fixed transform closer than this to the identity (m and rad) is not given a node of its own.
IDENTITY_TOL = 1e-13

_Z = np.array([0.0, 0.0, 1.0])


def _unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v)


def line_params(p, u, x_hint=None):
    """(gamma, epsilon, alpha, d, G): the first four parameters putting z on the line through `p`
    along unit `u` (antecedent coordinates), and G, the origin they give (a point of the line).

    x is the common perpendicular of the antecedent's z axis and the line; its sign follows
    `x_hint` where the geometry leaves it free (d may then be negative). For parallel axes
    the perpendicular may be taken at any height: it is taken through `p`.
    Callers must not pass ill-conditioned lines (see `is_ill_conditioned`).
    """
    p = np.asarray(p, dtype=float)
    u = _unit(u)
    hint = None if x_hint is None else np.asarray(x_hint, dtype=float)
    n = np.cross(_Z, u)
    sn = float(np.linalg.norm(n))
    if sn < PARALLEL_SIN:
        alpha = 0.0 if u[2] > 0 else math.pi
        v = np.array([p[0], p[1], 0.0])
        dist = float(np.linalg.norm(v))
        eps = float(p[2])
        if dist > 0.0:
            x = v / dist
            d = dist
            if hint is not None and float(hint @ x) < 0.0:
                x, d = -x, -dist
        else:  # coaxial: any x perpendicular to z; take the hint's projection when it has one
            x = np.array([1.0, 0.0, 0.0])
            d = 0.0
            if hint is not None and math.hypot(hint[0], hint[1]) > 1e-12:
                x = _unit([hint[0], hint[1], 0.0])
        gamma = math.atan2(x[1], x[0])
        G = np.array([0.0, 0.0, eps]) + d * np.array([math.cos(gamma), math.sin(gamma), 0.0])
        return gamma, eps, alpha, d, G
    # closest points: (0, 0, t) on z and p + s u on the line (standard two-line formula)
    b = float(u[2])
    up = float(u @ p)
    t = (p[2] - b * up) / (sn * sn)
    s = (b * p[2] - up) / (sn * sn)
    F = np.array([0.0, 0.0, t])
    G = p + s * u
    x = n / sn
    v = G - F
    side = float(v @ x)
    if hint is not None and abs(float(hint @ x)) > 1e-12:
        if float(hint @ x) < 0.0:
            x = -x
    elif side < 0.0:
        x = -x
    d = float(v @ x)
    gamma = math.atan2(x[1], x[0])
    alpha = math.atan2(float(np.cross(_Z, u) @ x), b)
    return gamma, float(t), alpha, d, G


def is_ill_conditioned(u) -> bool:
    """True when the line direction `u` is almost, but not exactly, parallel to z."""
    sn = float(np.linalg.norm(np.cross(_Z, _unit(u))))
    return PARALLEL_SIN <= sn < ILL_CONDITIONED_SIN


def _rotation_to(u, x_hint=None) -> np.ndarray:
    """A node transform (rotation only) whose z axis is the unit direction `u`."""
    g, e, a, d, _ = line_params(np.zeros(3), u, x_hint)
    return kk_transform(g, 0.0, a, 0.0, 0.0, 0.0)


def _single_transform_params(T: np.ndarray) -> KKParams:
    R, p = T[:3, :3], T[:3, 3]
    u = R[:, 2]
    g, e, a, d, G = line_params(p, u, x_hint=R[:, 0])
    pre = kk_transform(g, e, a, d, 0.0, 0.0)
    rel = pre[:3, :3].T @ R  # a rotation about z, by theta
    theta = math.atan2(rel[1, 0], rel[0, 0])
    r = float((p - G) @ pre[:3, 2])
    return (g, e, a, d, theta, r)


def transform_params(T) -> list[KKParams]:
    """Kleinfinger parameters of a rigid transform: one node, or two when ill-conditioned."""
    T = np.asarray(T, dtype=float)
    if is_ill_conditioned(T[:3, 2]):
        first = _rotation_to(T[:3, 2], T[:3, 0])
        return [_single_transform_params(first)] + [_single_transform_params(inverse(first) @ T)]
    return [_single_transform_params(T)]


def params_transform(params: list[KKParams]) -> np.ndarray:
    """The product of the node transforms of a parameter list."""
    T = np.eye(4)
    for pr in params:
        T = T @ kk_transform(*pr)
    return T


def joint_params(origin, axis, prismatic: bool):
    """A URDF joint (origin transform, unit axis in the joint frame) as CINEGEN nodes.

    Returns (pre, joint, after): `pre` a list (empty or one) of fixed-node parameters before
    the joint, `joint` the joint node's parameters (theta = 0 for revolute, r = 0 for
    prismatic: the joint variable equals the URDF joint value), and `after`, the fixed 4x4
    transform from the joint node to the URDF child link frame (identity in many URDFs):

        origin · motion(axis, q) == pre · joint(q) · after   exactly (to rounding)
    """
    origin = np.asarray(origin, dtype=float)
    axis = _unit(axis)
    u = origin[:3, :3] @ axis
    p = origin[:3, 3]
    hint = origin[:3, 0]
    pre: list[KKParams] = []
    head = np.eye(4)
    if is_ill_conditioned(u):
        head = _rotation_to(u, hint)
        pre.append(_single_transform_params(head))
        hi = inverse(head)
        u = hi[:3, :3] @ u
        p = hi[:3, :3] @ p + hi[:3, 3]
        hint = hi[:3, :3] @ hint
    g, e, a, d, G = line_params(p, u, x_hint=hint)
    if prismatic:
        joint = (g, e, a, d, 0.0, 0.0)  # origin at the foot G: r is the joint value
    else:
        r = float((p - G) @ kk_transform(g, e, a, d, 0.0, 0.0)[:3, 2])
        joint = (g, e, a, d, 0.0, r)  # origin at p, on the axis
    after = inverse(head @ kk_transform(*joint)) @ origin
    return pre, joint, after


def is_identity(T, tol: float = IDENTITY_TOL) -> bool:
    """True when a 4x4 rigid transform is the identity to `tol` (m and rad)."""
    T = np.asarray(T, dtype=float)
    return bool(np.abs(T[:3, :3] - np.eye(3)).max() <= tol and np.abs(T[:3, 3]).max() <= tol)
