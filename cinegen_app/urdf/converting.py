"""A checked URDF model → CINEGEN Robot / Document: exact Kleinfinger nodes, names, limits, mimic, visuals.

Node ids (deterministic): the URDF root link is node 0; then the joints are visited depth-first
from the root, each link's child joints in file order, and every node a joint needs gets the
next id in this order: an optional fixed frame that re-orients an ill-conditioned axis, the
joint's node, then (when the URDF child link frame differs from the joint's Kleinfinger frame)
a fixed frame carrying the child link's name. So the q order (`Kinematics.joints`) is the
depth-first joint order, and the node named after a URDF link has exactly that link's pose.

Names: the joint's node has `Link.name` = the URDF joint name; the node whose pose is the URDF
child link frame has its name (`Link.node_name`, or `Frame.name` for an inserted frame).
Fixed URDF joints become fixed `Link`s (so their joint names survive the round trip).
A floating joint whose parent is the root link is taken as a fixed base at its origin.
The home value of each joint (theta or r) is the URDF zero clipped into the joint's limits.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from ..model import Base, Document, Frame, Link, Mimic, Robot
from ..rotations import rpy_to_matrix
from .frames import is_identity, joint_params, transform_params
from .geometry import convert_collisions, convert_visuals
from .reading import UrdfJoint, UrdfModel, read_urdf

__all__ = ["robot_from_urdf", "document_from_urdf", "load_urdf", "node_names", "origin_matrix"]


def origin_matrix(xyz, rpy) -> np.ndarray:
    """The 4x4 transform of a URDF `<origin xyz rpy>` (rpy: fixed-axis roll, pitch, yaw)."""
    T = np.eye(4)
    T[:3, :3] = rpy_to_matrix(rpy)
    T[:3, 3] = np.asarray(xyz, dtype=float)
    return T


def node_names(robot: Robot) -> dict[str, int]:
    """{node name: node id} of a robot (base name, Link.node_name, Frame.name)."""
    out: dict[str, int] = {}
    if robot.base.name:
        out[robot.base.name] = 0
    for nid, link in sorted(robot.links.items()):
        if link.node_name:
            out[link.node_name] = nid
    for nid, frame in sorted(robot.frames.items()):
        if frame.name:
            out[frame.name] = nid
    return out


def _limits(j: UrdfJoint, warnings: list[str], source: str) -> tuple[float, float] | None:
    if j.type == "continuous" or j.unlimited:  # unlimited: its <limit> said so (reading warned)
        return None
    if j.lower is None and j.upper is None:
        warnings.append(f"{source}:{j.line}: warning: {j.type} joint {j.name!r} has no lower/upper limit: "
                        "taken as unlimited")
        return None
    lo = 0.0 if j.lower is None else float(j.lower)  # the URDF default of a missing bound
    hi = 0.0 if j.upper is None else float(j.upper)
    return (lo, hi)


class _Builder:
    def __init__(self, model: UrdfModel, robot: Robot):
        self.model = model
        self.robot = robot
        self.next_id = 1
        self.warnings = model.warnings
        self.joint_node: dict[str, int] = {}

    def new_id(self) -> int:
        nid = self.next_id
        self.next_id += 1
        return nid

    def fixed_frames(self, pred: int, params_list, name: str | None, line: int) -> int:
        for k, pr in enumerate(params_list):
            nid = self.new_id()
            g, e, a, d, th, r = pr
            last = k == len(params_list) - 1
            self.robot.frames[nid] = Frame(id=nid, pred=pred, gamma=g, epsilon=e, alpha=a, d=d, theta=th, r=r,
                                           name=name if last else None, line=line)
            pred = nid
        return pred

    def joint(self, j: UrdfJoint, pred: int) -> int:
        """Nodes of one URDF joint; returns the id of the node named after its child link."""
        T = origin_matrix(j.xyz, j.rpy)
        child_line = self.model.links[j.child].line
        if j.type in ("fixed", "floating"):
            if j.type == "floating":
                self.warnings.append(f"{self.model.source}:{j.line}: warning: floating joint {j.name!r} at the "
                                     "root is taken as a fixed base at its origin")
            params = transform_params(T)
            pred = self.fixed_frames(pred, params[:-1], None, j.line)
            g, e, a, d, th, r = params[-1]
            nid = self.new_id()
            self.robot.links[nid] = Link(id=nid, pred=pred, joint="fixed", gamma=g, epsilon=e, alpha=a, d=d,
                                         theta=th, r=r, name=j.name, node_name=j.child, line=j.line)
            self.joint_node[j.name] = nid
            return nid
        prismatic = j.type == "prismatic"
        pre, jp, after = joint_params(T, j.axis, prismatic)
        pred = self.fixed_frames(pred, pre, None, j.line)
        nid = self.new_id()
        g, e, a, d, th, r = jp
        named_here = is_identity(after)
        limits = _limits(j, self.warnings, self.model.source)
        home = 0.0 if limits is None else min(max(0.0, limits[0]), limits[1])  # URDF zero, into the limits
        if prismatic:
            r = home
        else:
            th = home
        link = Link(id=nid, pred=pred, joint="prismatic" if prismatic else "revolute", gamma=g, epsilon=e,
                    alpha=a, d=d, theta=th, r=r, limits=limits,
                    name=j.name, node_name=j.child if named_here else None, velocity=j.velocity, line=j.line)
        self.robot.links[nid] = link
        self.joint_node[j.name] = nid
        if named_here:
            return nid
        return self.fixed_frames(nid, transform_params(after), j.child, child_line)

    def build(self) -> None:
        m = self.model
        children = m.children()
        stack: list[tuple[UrdfJoint, int]] = [(j, 0) for j in reversed(children.get(m.root, []))]
        link_node = {m.root: 0}
        while stack:  # depth-first, children in file order
            j, pred = stack.pop()
            nid = self.joint(j, pred)
            link_node[j.child] = nid
            stack.extend((c, nid) for c in reversed(children.get(j.child, [])))
        for name, nid in link_node.items():
            node = self.robot.node(nid)
            node.visuals = convert_visuals(m, name, self.warnings)
            node.collision = convert_collisions(m, name, self.warnings)
        # a node whose URDF link has no <visual> (a flange, a tool frame, the frames between a joint
        # and its child link) is drawn with nothing generated; a <visual> whose mesh is missing still
        # gets generated geometry (with a warning). A URDF without any <visual> keeps generated
        # geometry everywhere, or nothing would be drawn.
        if any(link.visuals for link in m.links.values()):
            with_visual = {link_node[n] for n, link in m.links.items() if link.visuals and n in link_node}
            for nid in [0, *self.robot.links, *self.robot.frames]:
                self.robot.node(nid).draw_generated = nid in with_visual
        self.mimic()
        self.actuation()

    def mimic(self) -> None:
        by_name = {j.name: j for j in self.model.joints}
        for j in self.model.joints:
            if j.mimic is None:
                continue
            mult, off, cur = 1.0, 0.0, j
            while cur.mimic is not None:  # fold a chain into its free master (reading checked loops)
                mult, off = mult * cur.mimic.multiplier, off + mult * cur.mimic.offset
                cur = by_name[cur.mimic.joint]
            self.robot.links[self.joint_node[j.name]].mimic = Mimic(
                master=self.joint_node[cur.name], multiplier=mult, offset=off, line=j.mimic.line)

    def actuation(self) -> None:
        names = self.model.transmitted
        for link in self.robot.links.values():
            if link.movable and link.mimic is None:
                link.actuated = (link.name in names) if names else True


def robot_from_urdf(model: UrdfModel, robot: Robot | None = None) -> Robot:
    """Fill `robot` (or a new Robot named after the URDF) with the URDF tree; warnings go to model.warnings."""
    if robot is None:
        robot = Robot(name=model.name)
    robot.base = Base(name=model.root)
    robot.links = {}
    robot.frames = {}
    robot.path = model.folder
    src = Path(model.source.removesuffix(" (xacro-expanded)"))
    robot.urdf = src.resolve() if src.exists() else src
    _Builder(model, robot).build()
    return robot


def document_from_urdf(model: UrdfModel) -> Document:
    robot = robot_from_urdf(model)
    return Document(name=model.name, robots={robot.name: robot}, source=model.source,
                    warnings=list(model.warnings))


def load_urdf(path: str | os.PathLike, xacro_args: dict[str, str] | None = None) -> Document:
    """A `.urdf` or `.xacro` file as a Document with one robot (RaffError on bad input)."""
    return document_from_urdf(read_urdf(path, xacro_args))
