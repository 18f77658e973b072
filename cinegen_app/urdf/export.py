"""A CINEGEN robot's tree → URDF text (what URDF cannot say is dropped with a warning naming it).

Every named node becomes a URDF link of that name (unnamed nodes get `node<id>`; the base is
the root link). Chains of unnamed fixed nodes are folded into the next joint's `<origin>`, and
an unnamed joint node followed by the named frame of its child link (what `import` makes) is
written as one URDF joint whose axis is the joint's z seen from that frame, so a URDF read and
written back has the same links, joints, poses and limits. Numbers are written in full
(`repr`), so poses survive to rounding.

Dropped, with a warning: loop constraints, sensor constraints and sensor declarations,
obstacles, allowed collision pairs, acceleration limits (URDF has no such elements). Capsule
collision shapes are written as the cylinder on their segment (read back as the same capsule).
An unlimited prismatic joint is written with limits of +-1000 m (URDF has no unlimited slider).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from lxml import etree

from ..kinematics.transforms import kk_transform
from ..model import DEFAULT_MESH_SCALE, Document, Link, Robot, Visual
from ..rotations import matrix_to_rpy, rpy_to_matrix
from .frames import line_params

__all__ = ["robot_to_urdf", "document_to_urdf", "UNLIMITED_PRISMATIC"]

UNLIMITED_PRISMATIC = 1000.0  # m
#: Mesh formats URDF tools commonly read (others, e.g. NFF, get a warning).
URDF_MESH_SUFFIXES = (".stl", ".dae", ".obj", ".ply", ".glb", ".gltf")


def _num(x: float) -> str:
    x = float(x)
    return "0" if x == 0.0 else repr(x)


def _vec(v) -> str:
    return " ".join(_num(x) for x in v)


def _origin(parent, T: np.ndarray) -> None:
    rpy = matrix_to_rpy(T[:3, :3])
    if np.abs(T[:3, 3]).max() == 0.0 and np.abs(rpy).max() == 0.0:
        return
    etree.SubElement(parent, "origin", xyz=_vec(T[:3, 3]), rpy=_vec(rpy))


def _pose(xyz, rpy) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = rpy_to_matrix(rpy)
    T[:3, 3] = xyz
    return T


def _params(node) -> tuple:
    return (node.gamma, node.epsilon, node.alpha, node.d, node.theta, node.r)


class _Writer:
    def __init__(self, robot: Robot, folder: Path | None):
        self.robot = robot
        self.folder = folder
        self.warnings: list[str] = []
        self.names: dict[int, str] = {}
        taken = set()
        for nid in [0] + sorted(list(robot.links) + list(robot.frames)):
            node = robot.node(nid)
            name = robot.base.name if nid == 0 else (node.node_name if isinstance(node, Link) else node.name)
            if nid == 0 and not name:
                name = "base"
            if name and name not in taken:
                self.names[nid] = name
                taken.add(name)
        self.generated: dict[int, str] = {}
        self.taken = taken
        self.children: dict[int, list[int]] = {}
        for table in (robot.links, robot.frames):
            for nid, node in table.items():
                self.children.setdefault(node.pred, []).append(nid)
        for v in self.children.values():
            v.sort()
        self.joint_names: set[str] = set()
        self.root = etree.Element("robot", name=robot.name)

    def link_name(self, nid: int) -> str:
        if nid in self.names:
            return self.names[nid]
        if nid not in self.generated:
            base = f"node{nid}"
            name, k = base, 1
            while name in self.taken:
                k += 1
                name = f"{base}_{k}"
            self.taken.add(name)
            self.generated[nid] = name
        return self.generated[nid]

    def joint_name(self, wanted: str) -> str:
        name, k = wanted, 1
        while name in self.joint_names:
            k += 1
            name = f"{wanted}_{k}"
        self.joint_names.add(name)
        return name

    def bare(self, nid: int) -> bool:
        """An unnamed node without geometry: may be folded into its neighbours."""
        node = self.robot.node(nid)
        return (nid not in self.names and not node.visuals and not node.collision and not node.filenames)

    # -- geometry ----------------------------------------------------------------------------
    def mesh_ref(self, path: Path) -> str:
        """The mesh path relative to the written file when they share more than the root, else absolute."""
        p = Path(path).resolve()
        if p.suffix.lower() not in URDF_MESH_SUFFIXES:
            self.warnings.append(f"warning: mesh {p.name}: {p.suffix} files are read by CINEGEN only, "
                                 "not by other URDF tools")
        if self.folder is not None:
            try:
                if Path(os.path.commonpath([p, self.folder])) != Path(p.anchor):
                    return Path(os.path.relpath(p, self.folder)).as_posix()
            except ValueError:  # another drive
                pass
        return p.as_posix()

    def visual(self, el, v: Visual) -> None:
        vis = etree.SubElement(el, "visual")
        _origin(vis, _pose(v.xyz, v.rpy))
        geo = etree.SubElement(vis, "geometry")
        if v.kind == "mesh":
            attrs = {"filename": self.mesh_ref(v.filename)}
            if tuple(v.scale) != (1.0, 1.0, 1.0):
                attrs["scale"] = _vec(v.scale)
            etree.SubElement(geo, "mesh", **attrs)
        elif v.kind == "box":
            etree.SubElement(geo, "box", size=_vec(v.size))
        elif v.kind == "cylinder":
            etree.SubElement(geo, "cylinder", radius=_num(v.size[0]), length=_num(v.size[1]))
        else:
            etree.SubElement(geo, "sphere", radius=_num(v.size[0]))
        if v.color is not None:
            mat = etree.SubElement(vis, "material", name="rgb_%d_%d_%d" % tuple(v.color))
            etree.SubElement(mat, "color", rgba=_vec([c / 255.0 for c in v.color] + [v.opacity]))

    def geometry(self, el, nid: int) -> None:
        node = self.robot.node(nid)
        for v in node.visuals:
            self.visual(el, v)
        for f in node.filenames:  # RAFF graphics files: meshes in the node frame, mesh_scale m per unit
            s = getattr(node, "mesh_scale", DEFAULT_MESH_SCALE)
            self.visual(el, Visual(kind="mesh", filename=Path(f), scale=(s, s, s), color=node.color))
        for c in node.collision:
            col = etree.SubElement(el, "collision")
            p1, p2 = np.asarray(c.p1, float), np.asarray(c.p2, float)
            geo_parent = col
            if c.kind == "sphere" or np.linalg.norm(p2 - p1) == 0.0:
                etree.SubElement(col, "origin", xyz=_vec(p1))
                geo = etree.SubElement(geo_parent, "geometry")
                etree.SubElement(geo, "sphere", radius=_num(c.radius))
                continue
            axis = (p2 - p1) / np.linalg.norm(p2 - p1)
            g, _, a, _, _ = line_params(np.zeros(3), axis)
            R = kk_transform(g, 0.0, a, 0.0, 0.0, 0.0)
            R[:3, 3] = (p1 + p2) / 2.0
            _origin(col, R)
            geo = etree.SubElement(col, "geometry")
            etree.SubElement(geo, "cylinder", radius=_num(c.radius), length=_num(np.linalg.norm(p2 - p1)))

    # -- tree --------------------------------------------------------------------------------
    def link(self, nid: int) -> None:
        el = etree.SubElement(self.root, "link", name=self.link_name(nid))
        self.geometry(el, nid)

    def write_joint(self, name: str, kind: str, parent: int, child: int, origin: np.ndarray,
                    axis=None, link: Link | None = None) -> None:
        el = etree.SubElement(self.root, "joint", name=self.joint_name(name), type=kind)
        _origin(el, origin)
        etree.SubElement(el, "parent", link=self.link_name(parent))
        etree.SubElement(el, "child", link=self.link_name(child))
        if axis is not None:
            etree.SubElement(el, "axis", xyz=_vec(axis))
        if link is None:
            return
        attrs = {}
        if kind != "continuous":
            lo, hi = link.limits if link.limits is not None else (-UNLIMITED_PRISMATIC, UNLIMITED_PRISMATIC)
            if link.limits is None:
                self.warnings.append(f"warning: prismatic joint {link.joint_name!r} is unlimited: written with "
                                     f"limits +-{UNLIMITED_PRISMATIC:g} m")
            attrs.update(lower=_num(lo), upper=_num(hi))
        if link.velocity is not None:
            attrs["velocity"] = _num(link.velocity)
        elif attrs:
            self.warnings.append("warning: joints without a velocity limit are written without <limit "
                                 "velocity=...> (strict URDF parsers such as urdfdom require it)")
        if attrs:
            etree.SubElement(el, "limit", effort="0", **attrs)
        if link.acceleration is not None:
            self.warnings.append(f"warning: joint {link.joint_name!r}: acceleration limit dropped "
                                 "(URDF has none)")
        if link.mimic is not None:
            master = self.robot.links[link.mimic.master].joint_name
            etree.SubElement(el, "mimic", joint=master, multiplier=_num(link.mimic.multiplier),
                             offset=_num(link.mimic.offset))

    def walk(self, nid: int) -> None:
        self.link(nid)
        for c in self.children.get(nid, []):
            self.edge(nid, c, np.eye(4))

    def edge(self, parent: int, nid: int, acc: np.ndarray) -> None:
        """Write the joint(s) from URDF link `parent` down to node `nid` (acc: folded fixed nodes)."""
        node = self.robot.node(nid)
        kids = self.children.get(nid, [])
        if not node.movable:
            T = acc @ kk_transform(*_params(node))
            if self.bare(nid) and len(kids) == 1:
                self.edge(parent, kids[0], T)
                return
            jname = node.joint_name if isinstance(node, Link) else f"{self.link_name(nid)}_joint"
            self.write_joint(jname, "fixed", parent, nid, T)
            self.walk(nid)
            return
        g, e, a, d, th, r = _params(node)
        if node.joint == "revolute":
            O = acc @ kk_transform(g, e, a, d, 0.0, r)
            kind = "revolute" if node.limits is not None else "continuous"
        else:
            O = acc @ kk_transform(g, e, a, d, th, 0.0)
            kind = "prismatic"
        if self.bare(nid) and len(kids) == 1 and not self.robot.node(kids[0]).movable:
            child = kids[0]
            C = kk_transform(*_params(self.robot.node(child)))
            while self.bare(child) and len(self.children.get(child, [])) == 1 \
                    and not self.robot.node(self.children[child][0]).movable:
                child = self.children[child][0]
                C = C @ kk_transform(*_params(self.robot.node(child)))
            if kind == "prismatic" or np.abs(C[:2, 3]).max() <= 1e-12:
                # the axis passes through the child frame's origin: one URDF joint, axis seen from it
                self.write_joint(node.joint_name, kind, parent, child, O @ C, axis=C[:3, :3].T[:, 2], link=node)
                self.walk(child)
                return
        self.write_joint(node.joint_name, kind, parent, nid, O, axis=(0.0, 0.0, 1.0), link=node)
        self.walk(nid)

    def transmissions(self) -> None:
        movable = [lk for lk in self.robot.links.values() if lk.movable and lk.mimic is None]
        if all(lk.actuated for lk in movable):
            return
        for lk in sorted(movable, key=lambda x: x.id):
            if not lk.actuated:
                continue
            tr = etree.SubElement(self.root, "transmission", name=f"{lk.joint_name}_transmission")
            etree.SubElement(tr, "type").text = "transmission_interface/SimpleTransmission"
            etree.SubElement(tr, "joint", name=lk.joint_name)

    def dropped(self, doc: Document | None) -> None:
        rb = self.robot
        for lp in rb.loops:
            self.warnings.append(f"warning: loop constraint {lp.a}-{lp.b} ({lp.kind}) dropped: URDF describes "
                                 "trees only")
        for sc in rb.sensor_constraints:
            self.warnings.append(f"warning: sensor constraint on node {sc.node} (sensors "
                                 f"{' '.join(map(str, sc.sensors))}) dropped: URDF has no sensors")
        if rb.obstacles:
            self.warnings.append(f"warning: {len(rb.obstacles)} obstacle(s) dropped: URDF describes the robot only")
        if rb.allowed_collisions:
            self.warnings.append(f"warning: {len(rb.allowed_collisions)} allowed collision pair(s) dropped")
        if doc is not None:
            for sid, spec in doc.sensors.items():
                self.warnings.append(f"warning: sensor {sid} ({spec.device}) dropped: URDF has no sensors")
            if doc.obstacles:
                self.warnings.append(f"warning: {len(doc.obstacles)} shared obstacle(s) dropped")

    def write(self, doc: Document | None) -> str:
        self.root.append(etree.Comment(" written by CINEGEN (cinegen export): the tree of robot "
                                       f"{self.robot.name} "))
        self.walk(0)
        self.transmissions()
        self.dropped(doc)
        self.warnings = list(dict.fromkeys(self.warnings))  # each once, in order
        return etree.tostring(self.root, pretty_print=True, xml_declaration=True, encoding="utf-8").decode()


def robot_to_urdf(robot: Robot, folder: str | os.PathLike | None = None,
                  doc: Document | None = None) -> tuple[str, list[str]]:
    """(URDF text, warnings) for one robot; mesh paths relative to `folder` when given."""
    w = _Writer(robot, Path(folder).resolve() if folder is not None else None)
    return w.write(doc), w.warnings


def document_to_urdf(doc: Document, robot: str | None = None,
                     folder: str | os.PathLike | None = None) -> tuple[str, list[str]]:
    """(URDF text, warnings) for the named robot of a Document (or its only one).

    Raises ValueError naming the robots when `robot` is None and there are several, or unknown."""
    if robot is None:
        if len(doc.robots) != 1:
            raise ValueError(f"{doc.source}: {len(doc.robots)} robots ({', '.join(doc.robots)}): "
                             "choose one with --robot NAME")
        robot = next(iter(doc.robots))
    if robot not in doc.robots:
        raise ValueError(f"{doc.source}: no robot {robot!r} (robots: {', '.join(doc.robots)})")
    text, warnings = robot_to_urdf(doc.robots[robot], folder, doc)
    if len(doc.robots) > 1:
        others = [n for n in doc.robots if n != robot]
        warnings.append(f"warning: other robots not written: {', '.join(others)}")
    return text, warnings
