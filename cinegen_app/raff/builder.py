"""The semantic builder: named parse records -> `Document` in SI, with every check at its token.

Units (mm/deg -> m/rad), number bounds, ids, preds, cycles, limits and the node
fields are checked here; statements relating nodes (constraints, mimic, allowed
collisions) are in `relations.py`, collision shapes and obstacles in `shapes.py`.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import NamedTuple

from ..model import SENSOR_DEVICES, Base, Document, Frame, Link, Robot, SensorSpec
from .diagnostics import BLOCK_KEYWORDS, did_you_mean
from .errors import SourceText
from .grammar import (BaseBlock, Color, Constraint, Filenames, Flag, Limits, Mimic, NodeBlock, ObstacleBlock,
                      Parameters, RobotBlock, SensorBlock, Setting)
from .relations import Relations
from .shapes import Shapes
from .units import MAX_INT, MAX_LENGTH_MM, to_si
from .values import ValueReader, unquote

JOINT_TYPES = {"2": "revolute", "1": "prismatic", "0": "fixed",
               "revolute": "revolute", "prismatic": "prismatic", "fixed": "fixed"}


class NodeEntry(NamedTuple):
    """A link or frame as built, with the tokens later checks point at."""

    node: Link | Frame
    pred_tok: object | None
    id_tok: object
    mimic: Mimic | None


class Builder(ValueReader, Shapes, Relations):
    """Builds a Document from the records of `grammar.lark_parser().parse(text)`."""

    def __init__(self, t: SourceText, base_dir: Path):
        super().__init__(t, base_dir)
        self.obstacle_lines: dict[int, int] = {}  # obstacle id -> line (ids are unique in a file)

    # -- document
    def document(self, tree) -> Document:
        header, items = tree[0], tree[1:]
        doc = Document(name=unquote(header.name), source=self.t.source)
        robot_items = []
        for item in items:
            if isinstance(item, SensorBlock):
                spec = self.sensor(item)
                if spec.id in doc.sensors:
                    raise self.err(item.id, f"duplicate sensor {spec.id} (first declared at line "
                                            f"{doc.sensors[spec.id].line})")
                doc.sensors[spec.id] = spec
            else:
                robot_items.append(item)
        for item in robot_items:  # in file order (after the sensors, which robots refer to)
            if isinstance(item, ObstacleBlock):
                doc.obstacles.append(self.obstacle(item))
                continue
            robot = self.robot(item, doc)
            if robot.name in doc.robots:
                raise self.err(item.name, f"duplicate robot name '{robot.name}' (first defined at line "
                                          f"{doc.robots[robot.name].line})")
            doc.robots[robot.name] = robot
        doc.warnings = self.warnings
        return doc

    def sensor(self, block: SensorBlock) -> SensorSpec:
        sid = self.node_id(block.id, "sensor")
        spec = SensorSpec(id=sid, line=self.where(block.kw))
        seen: set[str] = set()
        device_given = False
        for f in block.fields:
            k, val = str(f.kw), f.value
            if k in seen:
                raise self.err(f.kw, f"duplicate '{k}' in sensor {sid}")
            seen.add(k)
            if k == "port":
                spec.port = unquote(val)
            elif k in ("translation", "rotation"):
                setattr(spec, k, self.integer(val, f"sensor {sid} {k} dof count", 0, 3))
            elif k == "device":
                dev = str(val)
                if dev not in SENSOR_DEVICES:
                    guess = did_you_mean(dev, SENSOR_DEVICES)
                    raise self.err(val, f"unknown sensor device '{dev}'"
                                   + (f"; did you mean '{guess}'?" if guess else "")
                                   + f" (one of {', '.join(SENSOR_DEVICES)})")
                spec.device = dev
                device_given = True
            elif k == "baud":
                spec.baud = self.integer(val, f"sensor {sid} baud", 1, 10_000_000)
        if spec.translation == 0 and spec.rotation == 0:
            raise self.err(block.id, f"sensor {sid} drives no degree of freedom (translation 0 and rotation 0)")
        if not device_given:
            spec.device = "spaceball" if spec.port is not None else "gizmo"
        return spec

    # -- robot
    def robot(self, block: RobotBlock, doc: Document) -> Robot:
        robot = Robot(name=unquote(block.name), line=self.where(block.kw))
        ids: dict[int, tuple[str, int]] = {}
        nodes: dict[int, NodeEntry] = {}
        files: list[tuple[object, list]] = []  # (owner, [string tokens])
        firsts: dict[str, object] = {}  # path / base / urdf: the first token of each
        self.name_tokens: dict[tuple[str, int], object] = {}  # ("node"|"joint", id) -> STRING token
        constraints, pairs, tree_tok = [], [], None
        for it in block.items:
            kw = str(it.kw)
            if kw in ("path", "base", "urdf"):
                if kw in firsts:
                    raise self.err(it.kw, f"duplicate '{kw}' in robot {robot.name} (first at line "
                                          f"{self.where(firsts[kw])})")
                firsts[kw] = it.kw
            if kw == "path":
                robot.path = self.resolve(it.value, None)
            elif kw == "urdf":
                robot.urdf = self.resolve(it.value, None)
            elif isinstance(it, BaseBlock):
                robot.base = Base()
                seen = self.fields(robot.base, "base", it.fields, files, BLOCK_KEYWORDS["base"])
                if "name" in seen:
                    self.name_tokens[("node", 0)] = seen["name"].value
                tree_tok = tree_tok or it.kw
            elif isinstance(it, NodeBlock):
                nid = self.node_id(it.id, kw)
                if nid in ids:
                    first = ids[nid]
                    raise self.err(it.id, f"duplicate id {nid}: {first[0]} {nid} is already defined at line "
                                          f"{first[1]} (links and frames share one id space)")
                ids[nid] = (kw, self.where(it.kw))
                nodes[nid] = self.node(kw, nid, it, files)
                tree_tok = tree_tok or it.kw
            elif isinstance(it, Constraint):
                constraints.append(it)
            elif isinstance(it, ObstacleBlock):
                robot.obstacles.append(self.obstacle(it))
            else:
                pairs.append(it)
        # graphics files, resolved against the robot's path (or the file's folder)
        for owner, toks in files:
            for tok in toks:
                p = self.resolve(tok, robot.path)
                owner.filenames.append(p)
                self.check_file(p, tok)
        for nid, entry in nodes.items():
            if isinstance(entry.node, Link):
                robot.links[nid] = entry.node
            else:
                robot.frames[nid] = entry.node
        self.check_tree(robot, nodes)
        if robot.urdf is not None:
            if tree_tok is not None:
                raise self.err(tree_tok, f"robot {robot.name} takes its tree from the urdf at line "
                                         f"{self.where(firsts['urdf'])}: it cannot also define base, link "
                                         f"or frame blocks")
            self.merge_urdf(robot, firsts["urdf"])
        names = self.name_index(robot)
        for nid, entry in nodes.items():
            if entry.mimic is not None:
                self.mimic(robot, names, entry.node, entry.mimic)
        self.check_mimic_chains(robot, nodes)
        for it in constraints:
            self.constraint(robot, doc, names, it)
        for it in pairs:
            self.allow_collision(robot, names, it)
        return robot

    def fields(self, obj, what: str, fields, files, allowed) -> dict[str, object]:
        """Fields every node has (filename, color, scale, name, collision) into obj; all by keyword."""
        seen: dict[str, object] = {}
        for f in fields:
            tag, kw = str(f.kw), f.kw
            if tag not in allowed:  # grammar prevents it; kept as a guard
                raise self.err(kw, f"'{tag}' is not allowed in {what}")
            if isinstance(f, Filenames):
                files.append((obj, list(f.files)))
                continue
            if tag in seen:
                raise self.err(kw, f"duplicate '{tag}' in {what} (first at line {self.where(seen[tag].kw)})")
            seen[tag] = f
            if isinstance(f, Color):
                obj.color = self.color(f, what)
            elif tag == "scale":
                s = self.number(f.value, f"{what} scale")
                if not 0 < s <= MAX_LENGTH_MM:
                    raise self.err(f.value, f"{what} scale must be > 0 and at most {MAX_LENGTH_MM:g} "
                                            f"(mm per mesh-file unit), got {f.value}")
                obj.mesh_scale = to_si(str(f.value), "mm")
            elif tag == "name":
                obj.name = self.text(f.value, f"name of {what}")
            elif tag == "collision":
                obj.collision = self.collision(f, what)
        return seen

    def color(self, f: Color, what: str) -> tuple[int, int, int]:
        vals = f.values
        if len(vals) == 1:
            s = unquote(vals[0])
            if not re.fullmatch(r"#[0-9A-Fa-f]{6}", s):
                raise self.err(vals[0], f"{what} color must be \"#rrggbb\" or {{ R G B }}, got {vals[0]}")
            return (int(s[1:3], 16), int(s[3:5], 16), int(s[5:7], 16))
        return tuple(self.integer(v, f"{what} color component", 0, 255) for v in vals)  # type: ignore[return-value]

    def node(self, tag: str, nid: int, block: NodeBlock, files) -> NodeEntry:
        what = f"{tag} {nid}"
        line = self.where(block.kw)
        node = Link(id=nid, pred=-1, line=line) if tag == "link" else Frame(id=nid, pred=-1, line=line)
        seen = self.fields(node, what, block.fields, files, BLOCK_KEYWORDS[tag])
        if "name" in seen:
            self.name_tokens[("joint" if tag == "link" else "node", nid)] = seen["name"].value
        pred_tok = None
        if "pred" in seen:
            pred_tok = seen["pred"].value
            s = str(pred_tok)
            if not re.fullmatch(r"[+-]?\d{1,12}", s) or not 0 <= int(s) <= MAX_INT:
                raise self.err(pred_tok, f"pred of {what} must be a node id (0 = base or a positive integer), got '{s}'")
            node.pred = int(s)
        params: dict[str, object] = {}
        if "parameters" in seen:
            p: Parameters = seen["parameters"]
            for param in p.params:
                k = str(param.kw)
                if k in params:
                    raise self.err(param.kw, f"duplicate parameter '{k}' in {what}")
                params[k] = param.value
                unit = "deg" if k in ("theta", "alpha", "gamma") else "mm"
                setattr(node, k, self.number(param.value, f"{what} {k}", unit))
        mimic = None
        if tag == "link":
            self.link_fields(node, what, seen, params)
            mimic = seen.get("mimic")
        return NodeEntry(node, pred_tok, block.id, mimic)

    def link_fields(self, node: Link, what: str, seen: dict, params: dict) -> None:
        """type, actuated, limits, body, velocity and acceleration of a link."""
        if "type" in seen:
            ttok = seen["type"].value
            jt = JOINT_TYPES.get(str(ttok))
            if jt is None:
                guess = did_you_mean(str(ttok), ["revolute", "prismatic", "fixed"])
                raise self.err(ttok, f"unknown joint type '{ttok}' for {what}"
                               + (f"; did you mean '{guess}'?" if guess else "")
                               + " (2 or revolute, 1 or prismatic, 0 or fixed)")
            node.joint = jt
        if "actuated" in seen:
            flag: Flag = seen["actuated"]
            node.actuated = True
            if node.joint == "fixed":
                raise self.err(flag.kw, f"{what} is fixed and cannot be actuated")
        if "body" in seen:
            node.node_name = self.text(seen["body"].value, f"body name of {what}")
            self.name_tokens[("node", node.id)] = seen["body"].value
        unit = "deg" if node.joint == "revolute" else "mm"
        for key in ("velocity", "acceleration"):
            if key in seen:
                f: Setting = seen[key]
                if node.joint == "fixed":
                    raise self.err(f.kw, f"{what} is a fixed joint and cannot have a {key} limit")
                shown = f"{unit}/s" if key == "velocity" else f"{unit}/s^2"
                setattr(node, key, self.positive(f.value, f"{what} {key}", unit, shown))
        if "limits" in seen:
            lim: Limits = seen["limits"]
            lkw, lo_tok, hi_tok = lim.kw, lim.lo, lim.hi
            if node.joint == "fixed":
                raise self.err(lkw, f"{what} is a fixed joint and cannot have limits")
            lo = self.number(lo_tok, f"{what} lower limit", unit)
            hi = self.number(hi_tok, f"{what} upper limit", unit)
            if lo > hi:
                raise self.err(lo_tok, f"{what}: lower limit {lo_tok} is above upper limit {hi_tok}")
            node.limits = (lo, hi)
            var = "theta" if node.joint == "revolute" else "r"
            home = getattr(node, var)
            if not lo <= home <= hi:
                at = params.get(var, lkw)
                shown = str(params[var]) if var in params else "0 (omitted)"
                raise self.err(at, f"{what}: home value {var} = {shown} {unit} is outside its limits "
                                   f"[{lo_tok}, {hi_tok}] {unit}")

    def check_tree(self, robot: Robot, nodes: dict[int, NodeEntry]) -> None:
        for nid, entry in nodes.items():
            what = f"{'link' if isinstance(entry.node, Link) else 'frame'} {nid}"
            if entry.pred_tok is None:
                raise self.err(entry.id_tok, f"{what} has no pred: it is not connected to the base "
                                             f"(add 'pred 0' to attach it to the base)")
            if entry.node.pred != 0 and entry.node.pred not in nodes:
                raise self.err(entry.pred_tok, f"pred of {what} is {entry.node.pred}, which is not defined "
                                               f"in robot {robot.name}")
        # cycles: follow preds; each node is visited once overall (linear)
        state: dict[int, int] = {0: 2}  # 1 = on current walk, 2 = reaches the base
        for start in nodes:
            walk = []
            n = start
            while state.get(n) is None:
                state[n] = 1
                walk.append(n)
                n = nodes[n].node.pred
            if state[n] == 1:  # back on this walk: a cycle
                cyc = walk[walk.index(n):]
                chain = " -> ".join(str(c) for c in cyc + [cyc[0]])
                raise self.err(nodes[cyc[0]].pred_tok, f"pred cycle in robot {robot.name}: {chain} "
                                                       f"(these nodes are not connected to the base)")
            for w in walk:
                state[w] = 2
