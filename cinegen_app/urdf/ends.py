"""The ends of a robot's tree a library robot is dragged by: its tool frames, hands and feet.

    end_nodes(robot)   # [node id, ...]: one per end of a movable chain, where a gizmo goes

Written by hand (no library names the end effectors of an arbitrary URDF tree). The rule, on
the converted robot's nodes, counting free joints (movable, not mimic):

1. An end is where a movable chain stops: a node below which no free joint is left.
2. A hand or a gripper is one end, at the link its fingers branch from: a node at least
   `HAND_DEPTH` free joints from the base with two or more moving branches, each with fewer
   free joints than the arm that carries them (the Panda's hand, Tiago's and a humanoid's
   palm; a humanoid's chest is not one, its arms are longer than its waist). A hand on its own
   (the Allegro hand branches at its base) keeps one end per finger.
3. Ends fewer than `MIN_DEPTH` free joints from the base (wheels, casters, rotors) are left out,
   unless no end is that deep: then the deepest ends are kept when two joints or more deep (a
   double pendulum, a two-joint leg); ends one joint deep (rotors) and robots without free
   joints get none.
4. At each end, the gizmo goes on the best-named link rigidly attached to it (`tool0`, a TCP, a
   grasping frame, a foot or a sole: `TOOL_WORDS` in that order), else on the end's own link.
"""

from __future__ import annotations

import re

from ..model import Robot

__all__ = ["end_nodes", "HAND_DEPTH", "MIN_DEPTH", "TOOL_WORDS"]

HAND_DEPTH = 3
MIN_DEPTH = 3
#: Name parts of the link a gizmo prefers at an end, best first ("ee", "eef" and "tcp" as whole words).
TOOL_WORDS = ("tcp", "tool", "grasp", "end_effector", "eef", "ee", "gripper", "palm", "hand", "tip", "sole", "foot")
_WHOLE_WORDS = ("tcp", "eef", "ee")


def _free(robot: Robot, nid: int) -> bool:
    link = robot.links.get(nid)
    return link is not None and link.movable and link.mimic is None


def _tool_rank(name: str) -> int:
    """The index in TOOL_WORDS of the best word `name` contains (len(TOOL_WORDS): none)."""
    low = name.lower()
    words = [w for w in re.split(r"[^a-z0-9]+", low) if w]
    for k, word in enumerate(TOOL_WORDS):
        if word in _WHOLE_WORDS:
            if any(w == word or re.fullmatch(word + r"\d*", w) for w in words):
                return k
        elif word in low:
            return k
    return len(TOOL_WORDS)


def end_nodes(robot: Robot) -> list[int]:
    """The node ids a library robot's gizmos drive, in depth-first order (see the module rule)."""
    children: dict[int, list[int]] = {}
    for nid, node in [*robot.links.items(), *robot.frames.items()]:
        children.setdefault(node.pred, []).append(nid)
    for kids in children.values():
        kids.sort()
    free_below: dict[int, int] = {}  # free joints in the subtree of each node, the node included
    moving_below: dict[int, int] = {}  # movable joints (mimic ones too) in the subtree
    stack, order = [0], []
    while stack:
        n = stack.pop()
        order.append(n)
        stack.extend(children.get(n, []))
    for n in reversed(order):
        link = robot.links.get(n)
        free_below[n] = int(_free(robot, n)) + sum(free_below[c] for c in children.get(n, []))
        moving_below[n] = int(link is not None and link.movable) + sum(moving_below[c] for c in children.get(n, []))
    ends: list[tuple[int, int]] = []  # (node, free joints from the base)
    stack = [(0, 0)]
    while stack:
        nid, depth = stack.pop()
        depth += int(_free(robot, nid))
        branches = [c for c in children.get(nid, []) if moving_below[c] > 0]
        if not branches or not any(free_below[c] for c in branches):  # only mimic joints below: an end
            if depth > 0:
                ends.append((nid, depth))
            continue
        if (len(branches) >= 2 and depth >= HAND_DEPTH
                and all(free_below[c] < depth for c in branches)):
            ends.append((nid, depth))  # a hand or a gripper: one end at its palm
            continue
        stack.extend((c, depth) for c in reversed(branches) if free_below[c] > 0)
    deepest = max((d for _, d in ends), default=0)
    keep = MIN_DEPTH if deepest >= MIN_DEPTH else max(deepest, 2)
    return [_tool_node(robot, nid, children) for nid, d in ends if d >= keep]


def _tool_node(robot: Robot, end: int, children: dict[int, list[int]]) -> int:
    """The best-named node rigidly attached to `end` (breadth first), else the end's own link."""
    named: list[tuple[int, int]] = []  # (rank, node) of the rigid named nodes, nearest first
    queue = [end]
    while queue:
        nid = queue.pop(0)
        name = _name(robot, nid)
        if name:
            named.append((_tool_rank(name), nid))
        queue.extend(c for c in children.get(nid, []) if not robot.links.get(c) or not robot.links[c].movable)
    if not named:
        return end
    best = min(rank for rank, _ in named)
    if best == len(TOOL_WORDS):
        return named[0][1]  # no tool-like name: the end's own link (the nearest named node)
    return next(nid for rank, nid in named if rank == best)


def _name(robot: Robot, nid: int) -> str | None:
    if nid == 0:
        return robot.base.name or None
    node = robot.node(nid)
    return getattr(node, "node_name", None) or (node.name if nid in robot.frames else None)
