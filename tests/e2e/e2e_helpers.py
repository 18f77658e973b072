"""End-to-end test helpers: a served `cinegen serve` stopped with a warning, waiting for a node to settle, robots and joints from poses."""

from __future__ import annotations

import signal
import time

import numpy as np

import truth


def load_robot(name: str):
    """The model.Robot of `robots/<name>.raff` (its first robot), parsed."""
    from cinegen_app import load_raff
    from cinegen_app.library import robots_dir

    doc = load_raff(robots_dir() / f"{name}.raff")
    return next(iter(doc.robots.values()))


def serving(srv, what: str):
    """Generator for a server fixture: yield the started `ServerProcess`, then stop it (SIGINT) and
    print a warning with its output when it did not exit cleanly; `what` names it in the warning."""
    try:
        yield srv
    finally:
        code = srv.stop()
        if code not in (0, -signal.SIGINT):
            print(f"warning: `{what}` exited with {code} on SIGINT:\n{srv.output}")


def settled(c, name: str, quiet: float = 0.3, timeout: float = 5.0) -> np.ndarray:
    """Wait until node `name` (a cinegen_app.client.Client scene node) has not moved for `quiet`
    seconds; return its pose."""
    deadline = time.monotonic() + timeout
    last, since = c.pose(name), time.monotonic()
    while time.monotonic() < deadline:
        time.sleep(0.05)
        now = c.pose(name)
        if np.abs(now - last).max() > 1e-7:
            last, since = now, time.monotonic()
        elif time.monotonic() - since >= quiet:
            return now
    raise AssertionError(f"{name} still moving after {timeout} s")


# ----------------------------------------------------------------------------- independent truth
# Khalil-Kleinfinger (modified DH with the gamma/epsilon pre-transform), written from the definition
# in tests/truth.py, not imported from cinegen_app.kinematics: i_T_j = Rz(gamma) Tz(epsilon) Rx(alpha)
# Tx(d) Rz(theta) Tz(r). The RAFF file (through the parser) only provides the numbers.


def joint_values_from_poses(robot, world_poses: dict, root: str) -> dict:
    """Joint values (rad / m) of every movable link, recovered from published world poses of
    `{root}/links/<id>` and `{root}/base`: A = Rz(g) Tz(e) Rx(a) Tx(d) is constant, so
    A^-1 pred_T_link = Rz(theta) Tz(r) gives theta (revolute) or r (prismatic)."""
    out = {}
    for jid, link in robot.links.items():
        if link.joint == "fixed":
            continue
        pred = f"{root}/base" if link.pred == 0 else f"{root}/links/{link.pred}"
        rel = np.linalg.inv(world_poses[pred]) @ world_poses[f"{root}/links/{jid}"]
        a = truth.kk_constant(link)
        m = np.linalg.inv(a) @ rel
        out[jid] = float(np.arctan2(m[1, 0], m[0, 0])) if link.joint == "revolute" else float(m[2, 3])
    return out
