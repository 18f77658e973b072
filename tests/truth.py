"""Independent reference code shared by the tests (NOT cinegen's kinematics).

Everything here is written from a published definition and imports nothing from cinegen_app;
the tests only feed it numbers (parsed models, cited dimensions) and compare cinegen against it.

- Khalil-Kleinfinger product (docs/raff.md): pred_T_j = Rz(gamma) Tz(epsilon) Rx(alpha) Tx(d) Rz(theta) Tz(r),
  over a parsed model (SI units), with joint values optionally overridden; loop residuals and an
  independent Gauss-Newton (finite differences) on the loop equations.
- Craig's modified-DH link matrix, entries as printed in Craig (eq. 3.6).
- Closed-form Delta kinematics: forward by three-sphere intersection, inverse per arm.

Importable as `truth` from any test: tests/ is on sys.path (pyproject.toml: pythonpath).
"""

from __future__ import annotations

import math

import numpy as np

# ----------------------------------------------------------------------------- Khalil-Kleinfinger


def rz(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])


def rx(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1.0]])


def trans(x=0.0, y=0.0, z=0.0):
    t = np.eye(4)
    t[:3, 3] = (x, y, z)
    return t


def kk(gamma, epsilon, alpha, d, theta, r):
    """The Khalil-Kleinfinger transform, one elementary factor after the other."""
    return rz(gamma) @ trans(z=epsilon) @ rx(alpha) @ trans(x=d) @ rz(theta) @ trans(z=r)


def kk_constant(node):
    """The joint-independent part Rz(gamma) Tz(epsilon) Rx(alpha) Tx(d) of a node's transform."""
    return rz(node.gamma) @ trans(z=node.epsilon) @ rx(node.alpha) @ trans(x=node.d)


def kk_node(node):
    """A model node's transform at its own theta / r."""
    return kk(node.gamma, node.epsilon, node.alpha, node.d, node.theta, node.r)


def joint_ids(robot):
    return sorted(i for i, link in robot.links.items() if link.joint != "fixed")


def home_values(robot):
    return {i: (robot.links[i].theta if robot.links[i].joint == "revolute" else robot.links[i].r)
            for i in joint_ids(robot)}


def fk(robot, q: dict | None = None):
    """{node: 4x4 base-frame pose}; q maps joint id -> value (SI), default the file's home."""
    q = q or {}
    nodes = {**robot.links, **robot.frames}
    poses = {0: np.eye(4)}

    def pose(nid):
        if nid in poses:
            return poses[nid]
        n = nodes[nid]
        theta, r = n.theta, n.r
        if nid in robot.links and n.joint == "revolute" and nid in q:
            theta = q[nid]
        if nid in robot.links and n.joint == "prismatic" and nid in q:
            r = q[nid]
        poses[nid] = pose(n.pred) @ kk(n.gamma, n.epsilon, n.alpha, n.d, theta, r)
        return poses[nid]

    for nid in nodes:
        pose(nid)
    return poses


def loop_error(poses, loop):
    """Residual vector of one loop cut: position (m), then orientation terms."""
    ta, tb = poses[loop.a], poses[loop.b]
    e = [ta[:3, 3] - tb[:3, 3]]
    if loop.kind == "rigid":
        e.append((ta[:3, :3] - tb[:3, :3]).ravel())
    elif loop.kind == "revolute":
        e.append(ta[:3, 2] - tb[:3, 2])
    return np.concatenate(e)


def all_loop_errors(robot, q=None):
    poses = fk(robot, q)
    if not robot.loops:
        return np.zeros(0)
    return np.concatenate([loop_error(poses, lp) for lp in robot.loops])


def close_loops(robot, q_fixed: dict, q0: dict, iters=60):
    """Gauss-Newton on the loop equations over the joints not in q_fixed (finite differences)."""
    free = [j for j in joint_ids(robot) if j not in q_fixed]
    x = np.array([q0[j] for j in free], dtype=float)

    def res(xv):
        return all_loop_errors(robot, {**q0, **q_fixed, **dict(zip(free, xv))})

    for _ in range(iters):
        f = res(x)
        if np.linalg.norm(f) < 1e-13:
            break
        jac = np.empty((f.size, x.size))
        h = 1e-7
        for k in range(x.size):
            dx = np.zeros_like(x)
            dx[k] = h
            jac[:, k] = (res(x + dx) - res(x - dx)) / (2 * h)
        x = x - np.linalg.lstsq(jac, f, rcond=None)[0]
    return {**q0, **q_fixed, **dict(zip(free, x))}, float(np.linalg.norm(res(x)))


# ----------------------------------------------------------------------------- Craig modified DH


def craig_mdh(a, alpha, d, theta):
    """Craig's modified-DH link matrix (a_{i-1}, alpha_{i-1}, d_i, theta_i), entries as printed in
    Craig (eq. 3.6)."""
    ct, st, ca, sa = np.cos(theta), np.sin(theta), np.cos(alpha), np.sin(alpha)
    return np.array([[ct, -st, 0, a],
                     [st * ca, ct * ca, -sa, -sa * d],
                     [st * sa, ct * sa, ca, ca * d],
                     [0, 0, 0, 1.0]])


# ----------------------------------------------------------------------------- Delta


def _rz3(phi):
    c, s = math.cos(phi), math.sin(phi)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def delta_fk(thetas, R, rp, La, Lb, phis):
    """Closed-form Delta forward kinematics (three-sphere intersection): platform centre (m, base
    frame) for motor angles (rad, arm below horizontal > 0). Arm i lies along azimuth phis[i], motor
    at radius R, upper arm La, forearm Lb, platform joints at radius rp. The centre is at distance Lb
    from each elbow shifted inward by rp; of the two intersections, the one below (the platform hangs
    under the base). Unreachable angles (the spheres do not meet) raise AssertionError."""
    centres = []
    for phi, t in zip(phis, thetas):
        u = np.array([math.cos(phi), math.sin(phi), 0.0])
        elbow = (R + La * math.cos(t)) * u + np.array([0.0, 0.0, -La * math.sin(t)])
        centres.append(elbow - rp * u)
    p1, p2, p3 = centres
    ex = (p2 - p1) / np.linalg.norm(p2 - p1)
    i = ex @ (p3 - p1)
    ey = p3 - p1 - i * ex
    ey /= np.linalg.norm(ey)
    ez = np.cross(ex, ey)
    d = np.linalg.norm(p2 - p1)
    j = ey @ (p3 - p1)
    x = d / 2  # equal radii
    y = (i * i + j * j) / (2 * j) - i * x / j
    z2 = Lb * Lb - x * x - y * y
    assert z2 >= 0, "unreachable motor angles"
    z = math.sqrt(z2)
    sols = [p1 + x * ex + y * ey + s * z * ez for s in (1, -1)]
    return min(sols, key=lambda p: p[2])


def delta_ik(P, R, rp, La, Lb, phis):
    """Closed-form Delta inverse kinematics: motor angles (rad, arm below horizontal > 0) that put
    the platform centre at P; same geometry parameters as delta_fk; elbow-out branch."""
    out = []
    for phi in phis:
        W = _rz3(phi).T @ np.asarray(P, float) + np.array([rp, 0, 0])  # chain frame
        # E = (R + La cos t, 0, -La sin t); |E - W|^2 = Lb^2
        dx = R - W[0]
        # (dx + La c)^2 + W1^2 + (La s + W2)^2 = Lb^2
        A = 2 * La * dx
        B = 2 * La * W[2]
        Cc = Lb ** 2 - dx ** 2 - W[1] ** 2 - W[2] ** 2 - La ** 2
        # A c + B s = Cc
        rho = math.hypot(A, B)
        base = math.atan2(B, A)
        d = math.acos(max(-1.0, min(1.0, Cc / rho)))
        # pick the elbow-out solution (elbow radially outside the motor): the one with larger E_x
        cands = [base + d, base - d]
        t = max(cands, key=lambda t: R + La * math.cos(t) - 1e-9 * abs(t))
        out.append(math.atan2(math.sin(t), math.cos(t)))
    return np.array(out)
