"""Robot fixtures built in Python from published tables and geometry (independent of RAFF files).

Panda: Franka Emika's published modified-DH table (frankaemika.github.io, "Robot and interface
specifications"). Puma 560: Craig's modified-DH parameters (as tabulated in Corke's toolbox,
`mdl_puma560akb`-style). Four-bar, Delta-equivalent 3-RUU, Stewart 6-UPS: built from geometry
with `kk_from_axis`.
"""

from __future__ import annotations

import glob
import math
import os

import numpy as np

import truth

from cinegen_app.kinematics.transforms import kk_from_axis, kk_transform
from cinegen_app.model import Frame, Link, LoopConstraint, Mimic, Robot

PI = math.pi

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
LIBRARY = sorted(glob.glob(os.path.join(ROOT, "robots", "*.raff")))


def library_robots():
    """[("file.raff:name", model.Robot)] for every robot of robots/*.raff."""
    from cinegen_app import load_raff
    out = []
    for path in LIBRARY:
        for name, robot in load_raff(path).robots.items():
            out.append((f"{os.path.basename(path)}:{name}", robot))
    return out

# Franka Panda, modified DH (Craig): a_{i-1}, d_i, alpha_{i-1}; flange d = 0.107
PANDA_MDH = [  # (a, d, alpha)
    (0.0, 0.333, 0.0),
    (0.0, 0.0, -PI / 2),
    (0.0, 0.316, PI / 2),
    (0.0825, 0.0, PI / 2),
    (-0.0825, 0.384, -PI / 2),
    (0.0, 0.0, PI / 2),
    (0.088, 0.0, PI / 2),
]
PANDA_FLANGE_D = 0.107
PANDA_LIMITS = [(-2.8973, 2.8973), (-1.7628, 1.7628), (-2.8973, 2.8973), (-3.0718, -0.0698),
                (-2.8973, 2.8973), (-0.0175, 3.7525), (-2.8973, 2.8973)]
PANDA_READY = np.array([0.0, -PI / 4, 0.0, -3 * PI / 4, 0.0, PI / 2, PI / 4])

# Puma 560, Craig's modified DH: a_{i-1}, d_i, alpha_{i-1}
PUMA_MDH = [
    (0.0, 0.0, 0.0),
    (0.0, 0.0, -PI / 2),
    (0.4318, 0.15005, 0.0),
    (0.0203, 0.4318, -PI / 2),
    (0.0, 0.0, PI / 2),
    (0.0, 0.0, -PI / 2),
]
PUMA_LIMITS = [(-2.7925, 2.7925), (-3.9270, 0.7854), (-0.7854, 3.9270), (-1.9199, 2.9671),
               (-1.7453, 1.7453), (-4.6426, 4.6426)]


def serial_mdh(name, table, limits=None, home=None, flange_d=None):
    links = {}
    for i, (a, d, alpha) in enumerate(table, start=1):
        links[i] = Link(id=i, pred=i - 1, joint="revolute", alpha=alpha, d=a, r=d,
                        theta=0.0 if home is None else float(home[i - 1]),
                        limits=None if limits is None else limits[i - 1])
    frames = {}
    if flange_d is not None:
        frames[len(table) + 1] = Frame(id=len(table) + 1, pred=len(table), r=flange_d)
    return Robot(name=name, links=links, frames=frames)


def panda():
    return serial_mdh("panda", PANDA_MDH, PANDA_LIMITS, PANDA_READY, PANDA_FLANGE_D)


def puma():
    return serial_mdh("puma560", PUMA_MDH, PUMA_LIMITS, np.zeros(6))


def serial_chain(n, seed=0):
    """A serial chain of n revolute links with random Kleinfinger parameters (bench/scale)."""
    rng = np.random.default_rng(seed)
    links = {}
    for i in range(1, n + 1):
        links[i] = Link(id=i, pred=i - 1, joint="revolute", alpha=float(rng.uniform(-PI, PI)),
                        d=float(rng.uniform(0, 0.6 / n)), r=float(rng.uniform(0, 0.6 / n)),
                        theta=float(rng.uniform(-1, 1)))
    return Robot(name=f"chain{n}", links=links)


# ---------------------------------------------------------------- four-bar
FOURBAR = dict(ground=0.30, crank=0.10, coupler=0.35, rocker=0.20)


def fourbar_rocker_angle(theta1, ground, crank, coupler, rocker, branch=1):
    """Closed form (circle intersection): absolute rocker angle phi for crank angle theta1."""
    P = np.array([crank * math.cos(theta1), crank * math.sin(theta1)])
    O = np.array([ground, 0.0])
    v = P - O
    L = float(np.linalg.norm(v))
    # point Q with |Q-O| = rocker and |Q-P| = coupler
    a = (rocker ** 2 - coupler ** 2 + L ** 2) / (2 * L)
    h = math.sqrt(max(rocker ** 2 - a ** 2, 0.0))
    u = v / L
    Q = O + a * u + branch * h * np.array([-u[1], u[0]])
    return math.atan2(Q[1] - O[1], Q[0] - O[0]), P, Q


def fourbar(theta1=1.0, branch=1, perturb=0.0):
    """Planar four-bar cut at the coupler-rocker revolute joint (loop kind revolute).

    base -> 1 crank (revolute at the origin) -> 2 coupler (revolute at the crank tip) -> frame 4
    at the coupler tip; base -> 3 rocker (revolute at (ground, 0)) -> frame 5 at its tip.
    Home values from the closed form (plus `perturb` rad on the coupler to leave the loop open).
    """
    g, a, b, c = FOURBAR["ground"], FOURBAR["crank"], FOURBAR["coupler"], FOURBAR["rocker"]
    phi, P, Q = fourbar_rocker_angle(theta1, g, a, b, c, branch)
    coupler_abs = math.atan2(Q[1] - P[1], Q[0] - P[0])
    links = {
        1: Link(id=1, pred=0, theta=theta1, actuated=True),
        2: Link(id=2, pred=1, d=a, theta=coupler_abs - theta1 + perturb),
        3: Link(id=3, pred=0, d=g, theta=phi),
    }
    frames = {4: Frame(id=4, pred=2, d=b), 5: Frame(id=5, pred=3, d=c)}
    return Robot(name="fourbar", links=links, frames=frames, loops=[LoopConstraint(4, 5, "revolute")])


# ---------------------------------------------------------------- Delta (3-RUU)
DELTA = dict(R=0.20, rp=0.05, La=0.20, Lb=0.45, home=(0.0, 0.0, -0.35))
DELTA_PHI = (0.0, 2 * PI / 3, 4 * PI / 3)


def _rz3(phi):
    c, s = math.cos(phi), math.sin(phi)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def _delta_geometry(R, rp, La, Lb):
    return (DELTA["R"] if R is None else R, DELTA["rp"] if rp is None else rp,
            DELTA["La"] if La is None else La, DELTA["Lb"] if Lb is None else Lb)


def delta_ik(P, R=None, rp=None, La=None, Lb=None, phis=DELTA_PHI):
    """Closed-form Delta inverse kinematics (tests/truth.py), default geometry DELTA."""
    return truth.delta_ik(P, *_delta_geometry(R, rp, La, Lb), phis)


def delta_fk(theta, R=None, rp=None, La=None, Lb=None, phis=DELTA_PHI):
    """Closed-form Delta forward kinematics (three spheres, tests/truth.py), default geometry DELTA."""
    return truth.delta_fk(theta, *_delta_geometry(R, rp, La, Lb), phis)


class _Builder:
    """Adds links whose z axes lie on given lines (base coordinates), at theta = r = 0."""

    def __init__(self):
        self.links: dict[int, Link] = {}
        self.frames: dict[int, Frame] = {}
        self.poses = {0: np.eye(4)}
        self.next_id = 1

    def add(self, pred, point, direction, joint="revolute", r=0.0, frame=False, actuated=False,
            limits=None):
        g, e, a, d = kk_from_axis(self.poses[pred], point, direction)
        nid = self.next_id
        self.next_id += 1
        if frame:
            self.frames[nid] = Frame(id=nid, pred=pred, gamma=g, epsilon=e, alpha=a, d=d, r=r)
        else:
            self.links[nid] = Link(id=nid, pred=pred, joint=joint, gamma=g, epsilon=e, alpha=a, d=d,
                                   r=r, actuated=actuated, limits=limits)
        self.poses[nid] = self.poses[pred] @ kk_transform(g, e, a, d, 0.0, r)
        return nid

    def add_frame_pose(self, pred, base_T_frame):
        """A fixed frame with an exact pose (orientation included), via two Kleinfinger steps."""
        # z axis on the target z line, then a fixed rotation about z to line x up
        nid = self.add(pred, base_T_frame[:3, 3], base_T_frame[:3, 2], frame=True)
        X = self.poses[nid]
        fr = self.frames[nid]
        x_now = X[:3, 0]
        x_want = base_T_frame[:3, 0]
        z = X[:3, 2]
        th = math.atan2(np.cross(x_now, x_want) @ z, x_now @ x_want)
        off = (X[:3, :3].T @ (base_T_frame[:3, 3] - X[:3, 3]))[2]
        fr.theta = th
        fr.r = off
        self.poses[nid] = self.poses[pred] @ kk_transform(fr.gamma, fr.epsilon, fr.alpha, fr.d, th, off)
        return nid


def delta():
    """Delta-equivalent 3-RUU: per chain R(t) - U(t, n) - U(n, t), with t the motor axis; chain 1
    carries the platform, chains 2 and 3 are cut at their last revolute (loop kind revolute).

    Returns (robot, info) with info: motor ids, platform frame id, home platform position.
    """
    R, rp, La = DELTA["R"], DELTA["rp"], DELTA["La"]
    P = np.array(DELTA["home"])
    th = delta_ik(P)
    bld = _Builder()
    motors, ends = [], []
    platform = None
    for k, (phi, t) in enumerate(zip(DELTA_PHI, th)):
        Rz = _rz3(phi)
        tdir = Rz @ np.array([0, 1.0, 0])  # motor axis (tangent)
        B = Rz @ np.array([R, 0, 0])
        E = Rz @ np.array([R + La * math.cos(t), 0, -La * math.sin(t)])
        W = P + Rz @ np.array([rp, 0, 0])
        fdir = (W - E) / np.linalg.norm(W - E)
        ndir = np.cross(tdir, fdir)
        ndir /= np.linalg.norm(ndir)
        m = bld.add(0, B, tdir, actuated=True, limits=(-PI / 2, PI / 2))
        motors.append(m)
        j1 = bld.add(m, E, tdir)
        j2 = bld.add(j1, E, ndir)
        j3 = bld.add(j2, W, ndir)
        if k == 0:
            j4 = bld.add(j3, W, tdir)
            pose = np.eye(4)
            pose[:3, 3] = P
            platform = bld.add_frame_pose(j4, pose)
            for kk, phi2 in enumerate(DELTA_PHI[1:], start=1):
                W2 = P + _rz3(phi2) @ np.array([rp, 0, 0])
                ends.append(bld.add(platform, W2, _rz3(phi2) @ np.array([0, 1.0, 0]), frame=True))
        else:
            end = bld.add(j3, W, tdir, frame=True)
            ends.append(end)
    # ends: [platform-side frame chain 2, chain 3, chain-2 end, chain-3 end]
    loops = [LoopConstraint(ends[2], ends[0], "revolute"), LoopConstraint(ends[3], ends[1], "revolute")]
    robot = Robot(name="delta", links=bld.links, frames=bld.frames, loops=loops)
    return robot, dict(motors=motors, platform=platform, home=P, motor_home=th)


# ---------------------------------------------------------------- Stewart (6-UPS)
STEWART = dict(base_r=0.30, plat_r=0.15, height=0.45)


def stewart_points():
    Rb, Rp = STEWART["base_r"], STEWART["plat_r"]
    b, a = [], []
    for k in range(3):
        for s in (-1, 1):
            ang_b = 2 * PI * k / 3 + s * math.radians(15)
            ang_p = 2 * PI * k / 3 + PI / 3 - s * math.radians(45) + (PI / 3 if False else 0)
            b.append(np.array([Rb * math.cos(ang_b), Rb * math.sin(ang_b), 0.0]))
            a.append(np.array([Rp * math.cos(ang_p), Rp * math.sin(ang_p), 0.0]))
    return b, a


def stewart_leg_lengths(base_T_platform):
    """Closed-form Stewart inverse kinematics: |p + R a_i - b_i|."""
    b, a = stewart_points()
    R, p = base_T_platform[:3, :3], base_T_platform[:3, 3]
    return np.array([np.linalg.norm(p + R @ ai - bi) for ai, bi in zip(a, b)])


def stewart():
    """6-UPS: leg 1 U-P-S carries the platform; legs 2-6 U-P cut with spherical loops."""
    b, a = stewart_points()
    home = np.eye(4)
    home[2, 3] = STEWART["height"]
    bld = _Builder()
    legs = []
    platform = None
    tips = []
    for k in range(6):
        A = home[:3, 3] + a[k]
        u = (A - b[k]) / np.linalg.norm(A - b[k])
        ax1 = np.cross(u, [0, 0, 1.0])
        ax1 /= np.linalg.norm(ax1)
        ax2 = np.cross(u, ax1)
        u1 = bld.add(0, b[k], ax1)
        u2 = bld.add(u1, b[k], ax2)
        L = float(np.linalg.norm(A - b[k]))
        pr = bld.add(u2, b[k], u, joint="prismatic", actuated=True, limits=(0.2, 0.9))
        bld.links[pr].r = L
        bld.poses[pr] = bld.poses[u2] @ kk_transform(*(getattr(bld.links[pr], x) for x in
                                                       ("gamma", "epsilon", "alpha", "d")), 0.0, L)
        legs.append(pr)
        if k == 0:
            s1 = bld.add(pr, A, ax1)
            s2 = bld.add(s1, A, ax2)
            s3 = bld.add(s2, A, u)
            platform = bld.add_frame_pose(s3, home)
        else:
            tips.append(bld.add(pr, A, u, frame=True))
    loops = []
    for k in range(1, 6):
        A = home[:3, 3] + a[k]
        f = bld.add(platform, A, [0, 0, 1.0], frame=True)
        loops.append(LoopConstraint(tips[k - 1], f, "spherical"))
    robot = Robot(name="stewart", links=bld.links, frames=bld.frames, loops=loops)
    return robot, dict(legs=legs, platform=platform, home=home)


# ---------------------------------------------------------------- random trees
def random_tree(seed, n_nodes=8):
    rng = np.random.default_rng(seed)
    links, frames = {}, {}
    for nid in range(1, n_nodes + 1):
        pred = int(rng.integers(0, nid))
        while pred in frames and rng.random() < 0.7:
            pred = int(rng.integers(0, nid))
        pars = dict(gamma=float(rng.uniform(-PI, PI)), epsilon=float(rng.uniform(-0.2, 0.2)),
                    alpha=float(rng.uniform(-PI, PI)), d=float(rng.uniform(0, 0.3)),
                    theta=float(rng.uniform(-PI, PI)), r=float(rng.uniform(-0.2, 0.2)))
        kind = rng.choice(["revolute", "revolute", "prismatic", "fixed", "frame"])
        if kind == "frame":
            frames[nid] = Frame(id=nid, pred=pred, **pars)
        else:
            links[nid] = Link(id=nid, pred=pred, joint=str(kind), **pars)
    return Robot(name=f"tree{seed}", links=links, frames=frames)


def gripper(multiplier=1.0, offset=0.0, b_limits=(0.0, 0.03)) -> Robot:
    """A turning wrist (z, 0.1 m up) with two prismatic fingers along -y and +y of the wrist;
    finger b mimics finger a."""
    links = {
        1: Link(id=1, pred=0, r=0.1, limits=(-math.pi, math.pi), name="wrist"),
        2: Link(id=2, pred=1, joint="prismatic", alpha=math.pi / 2, limits=(0.0, 0.04), name="finger_a_joint",
                node_name="finger_a"),
        3: Link(id=3, pred=1, joint="prismatic", alpha=-math.pi / 2, limits=b_limits, name="finger_b_joint",
                node_name="finger_b", mimic=Mimic(2, multiplier, offset)),
    }
    frames = {4: Frame(id=4, pred=2, r=0.01, name="tip_a")}
    return Robot(name="gripper", links=links, frames=frames)
