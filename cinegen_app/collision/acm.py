"""Allowed-collision matrix: which node pairs the self-collision check skips, and why (numpy).

Follows what MoveIt's setup assistant computes (moveit_setup_srdf_plugins,
compute_default_collisions.cpp; https://moveit.picknik.ai/main/doc/examples/setup_assistant/
setup_assistant_tutorial.html, "Self-Collisions"): of all pairs of nodes carrying shapes,
exclude, in this order,

- "same body": nodes rigidly attached (a chain of fixed joints / frames between them);
- "fixed": neither node is moved by any joint (their distance never changes);
- "adjacent": the two bodies are joined by one joint (a node and its antecedent);
- "loop joint": the two bodies meet at a cut loop joint (`LoopConstraint`);
- "allowed in file": listed in `Robot.allowed_collisions`;
- "in contact at home": closer than `home_tolerance` (by default twice the contact tolerance) at
  the home configuration: a pair that starts at its margin would hold the arm from the start
  and show it at the margin at rest;
- "always in contact": touching in every random sample (fraction configurable);
- "never in contact": touching in no random sample (N configurations drawn uniformly within the
  joint limits; with closed loops each sample is first closed by the caller's `close_loops`,
  unclosable ones are dropped).

Everything else is checked. "Touching" is a surface distance <= `contact_tolerance`, by default
the default safety margin (a pair closer than the margin at home would start the solver in
violation).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from . import reference
from .rows import DEFAULT_SAFETY

__all__ = ["CollisionMatrix", "allowed_collision_matrix", "format_matrix", "summary_lines", "rigid_bodies",
           "REASONS"]

REASONS = ("same body", "fixed", "adjacent", "loop joint", "allowed in file", "in contact at home",
           "always in contact", "never in contact")


@dataclass
class CollisionMatrix:
    """checked: node pairs (a < b) the self-collision rows use; excluded: (a, b, reason)."""

    checked: list[tuple[int, int]] = field(default_factory=list)
    excluded: list[tuple[int, int, str]] = field(default_factory=list)
    samples: int = 0  # random configurations actually used

    def reason(self, a: int, b: int) -> str | None:
        """Why the pair is excluded, None when it is checked."""
        a, b = min(a, b), max(a, b)
        for x, y, why in self.excluded:
            if (x, y) == (a, b):
                return why
        return None


def rigid_bodies(robot) -> dict[int, int]:
    """{node id: body id}: nodes joined by fixed joints share a body (the id of its root node)."""
    body: dict[int, int] = {0: 0}
    nodes = {**robot.links, **robot.frames}
    pending = sorted(nodes)
    while pending:
        rest = []
        for nid in pending:
            node = nodes[nid]
            if node.pred in body:
                body[nid] = body[node.pred] if getattr(node, "joint", "fixed") == "fixed" else nid
            else:
                rest.append(nid)
        if len(rest) == len(pending):  # disconnected: its own body
            for nid in rest:
                body[nid] = nid
            break
        pending = rest
    return body


def _world(poses, sp):
    """(B, 2, 3) shape ends for poses (B, 4, 4)."""
    return np.einsum("bij,ej->bei", poses[:, :3, :3], sp) + poses[:, None, :3, 3]


def _min_distance(Pa, shapes_a, Pb, shapes_b):
    """(B,) smallest surface distance between the shapes of two nodes at B poses."""
    best = None
    for sa in shapes_a:
        ea = _world(Pa, np.array([sa.p1, sa.p2 if sa.kind == "capsule" else sa.p1]))
        for sb in shapes_b:
            eb = _world(Pb, np.array([sb.p1, sb.p2 if sb.kind == "capsule" else sb.p1]))
            d = reference.segment_segment(ea[:, 0], ea[:, 1], np.full(len(Pa), sa.radius),
                                  eb[:, 0], eb[:, 1], np.full(len(Pb), sb.radius))[0]
            best = d if best is None else np.minimum(best, d)
    return best


#: q -> q with the loops closed, or None when they do not close (e.g. `avoid.loop_closer(kin)`).
LoopCloser = Callable[[np.ndarray], "np.ndarray | None"]


def _samples(kin, count: int, rng, close_loops: LoopCloser | None) -> np.ndarray:
    lo, hi = kin.limits[:, 0].copy(), kin.limits[:, 1].copy()
    home = kin.home()
    unl = ~np.isfinite(lo) | ~np.isfinite(hi)
    lo[unl] = np.where(kin.revolute[unl], home[unl] - np.pi, home[unl] - 0.1)
    hi[unl] = np.where(kin.revolute[unl], home[unl] + np.pi, home[unl] + 0.1)
    Q = rng.uniform(lo, hi, size=(count, kin.n))
    if not kin.loops:
        return Q
    if close_loops is None:
        raise ValueError(f"robot {kin.name!r} has closed loops: its samples need close_loops "
                         f"(q -> closed q or None, e.g. collision.avoid.loop_closer(kin))")
    closed = []
    for q in Q:
        qc = close_loops(q)
        if qc is not None:
            closed.append(qc)
    return np.array(closed).reshape(-1, kin.n)


def allowed_collision_matrix(kin, shapes: dict, samples: int = 1000, seed: int = 0,
                             contact_tolerance: float = DEFAULT_SAFETY,
                             home_tolerance: float | None = None,
                             always_fraction: float = 1.0,
                             close_loops: LoopCloser | None = None) -> CollisionMatrix:
    """The checked and excluded node pairs of `kin.robot` with `shapes` ({node: shapes});
    close_loops closes the random samples of a closed-loop robot (required with loops)."""
    robot = kin.robot
    body = rigid_bodies(robot)
    moving = {nid for nid in kin.nodes if kin.path(nid)}
    allowed = {(min(a, b), max(a, b)) for a, b in robot.allowed_collisions}
    loops = {(min(body[lp.a], body[lp.b]), max(body[lp.a], body[lp.b])) for lp in robot.loops}
    ids = sorted(nid for nid, s in shapes.items() if s and nid in kin.index)
    out = CollisionMatrix()
    candidates = []
    for i, a in enumerate(ids):
        for b in ids[i + 1:]:
            ba, bb = body[a], body[b]
            pb = robot.pred_of(bb)
            pa = robot.pred_of(ba)
            if ba == bb:
                why = "same body"
            elif a not in moving and b not in moving:
                why = "fixed"
            elif (pb is not None and body[pb] == ba) or (pa is not None and body[pa] == bb):
                why = "adjacent"
            elif (min(ba, bb), max(ba, bb)) in loops:
                why = "loop joint"
            elif (a, b) in allowed:
                why = "allowed in file"
            else:
                candidates.append((a, b))
                continue
            out.excluded.append((a, b, why))
    if candidates:
        index = kin.index
        home = kin.forward_batch(kin.home()[None])
        at_home = 2.0 * contact_tolerance if home_tolerance is None else home_tolerance
        left = []
        for a, b in candidates:
            d = _min_distance(home[:, index[a]], shapes[a], home[:, index[b]], shapes[b])
            if d[0] <= at_home:
                out.excluded.append((a, b, "in contact at home"))
            else:
                left.append((a, b))
        Q = (_samples(kin, samples, np.random.default_rng(seed), close_loops) if samples > 0
             else np.zeros((0, kin.n)))
        out.samples = len(Q)
        if len(Q):
            F = kin.forward_batch(Q)
            for a, b in left:
                touching = _min_distance(F[:, index[a]], shapes[a], F[:, index[b]], shapes[b]) <= contact_tolerance
                frac = float(touching.mean())
                if frac >= always_fraction:
                    out.excluded.append((a, b, "always in contact"))
                elif frac == 0.0:
                    out.excluded.append((a, b, "never in contact"))
                else:
                    out.checked.append((a, b))
        else:
            out.checked.extend(left)
    out.excluded.sort(key=lambda e: (REASONS.index(e[2]), e[0], e[1]))
    return out


def format_matrix(matrix: CollisionMatrix, robot=None) -> list[str]:
    """Lines for `cinegen check`: the checked pairs, then every excluded pair with its reason."""
    def name(nid):
        if robot is None or nid == 0:
            return "base" if nid == 0 else str(nid)
        label = robot.name_of(nid)
        return f"{nid} ({label})" if label else str(nid)

    lines = [f"self-collision: {len(matrix.checked)} pair(s) checked, {len(matrix.excluded)} excluded"
             + (f" ({matrix.samples} random samples)" if matrix.samples else "")]
    if matrix.checked:
        lines.append("  checked: " + ", ".join(f"{name(a)}-{name(b)}" for a, b in matrix.checked))
    for a, b, why in matrix.excluded:
        lines.append(f"  excluded {name(a)} - {name(b)}: {why}")
    return lines


def summary_lines(robot, samples: int = 1000, closer: Callable[..., LoopCloser] | None = None) -> list[str]:
    """`format_matrix` of a robot's automatic shapes and matrix, or one line saying why not;
    closer(kin) gives the loop closer of a closed-loop robot (e.g. `avoid.loop_closer`)."""
    from ..kinematics import Kinematics, KinematicsError
    from .shapes import ShapeError, node_shapes

    try:
        shapes = node_shapes(robot)
        if not shapes:
            return ["self-collision: no collision shapes"]
        kin = Kinematics(robot)
        close = closer(kin) if (closer is not None and kin.loops) else None
        return format_matrix(allowed_collision_matrix(kin, shapes, samples, close_loops=close), robot)
    except (KinematicsError, ShapeError) as e:
        return [f"self-collision: ? ({e})"]
