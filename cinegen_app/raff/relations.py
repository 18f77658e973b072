"""Statements relating nodes (constraints, mimic joints, allowed pairs, names) and the urdf hook.

Nodes are named by id or by quoted name (node names first, then joint names).
"""

from __future__ import annotations

from ..model import LOOP_KINDS, Document, Link, LoopConstraint, Mimic, Robot, SensorConstraint
from .diagnostics import did_you_mean
from .errors import RaffError
from .grammar import AllowCollision, Constraint, NodeRef, Setting
from .grammar import Mimic as MimicBlock
from .values import unquote


class Names:
    """The node names (base, link bodies, frames) and joint names of one robot, each unique."""

    def __init__(self, nodes: dict[str, int], joints: dict[str, int]):
        self.nodes = nodes
        self.joints = joints

    def lookup(self, name: str) -> int | None:
        """A node name first, then a joint name (a joint names the link it moves)."""
        if name in self.nodes:
            return self.nodes[name]
        return self.joints.get(name)


class Relations:
    """Mixin of the builder (needs ValueReader's err/number/integer/where and `name_tokens`)."""

    name_tokens: dict

    # -- names
    def name_index(self, robot: Robot) -> Names:
        nodes: dict[str, int] = {}
        joints: dict[str, int] = {}
        owners = [(0, robot.base.name, "node")]
        for link in robot.links.values():
            owners.append((link.id, link.node_name, "node"))
            owners.append((link.id, link.name, "joint"))
        owners += [(f.id, f.name, "node") for f in robot.frames.values()]
        for nid, name, space in owners:
            if name is None:
                continue
            table = nodes if space == "node" else joints
            if name in table:
                tok = self.name_tokens.get((space, nid))
                what = "node" if space == "node" else "joint"
                msg = (f"duplicate {what} name '{name}' in robot {robot.name}: node {table[name]} already "
                       f"has it")
                if tok is None:
                    raise RaffError(msg, self.t.source, robot.line, 1, self.t.display_text())
                raise self.err(tok, msg)
            table[name] = nid
        return Names(nodes, joints)

    def ref(self, tok, robot: Robot, names: Names, what: str) -> int:
        """A node id (NUMBER, not checked for existence here) or a quoted node or joint name."""
        if tok.type != "STRING":
            return self.integer(tok, what, 0)
        name = unquote(tok)
        nid = names.lookup(name)
        if nid is None:
            known = list(names.nodes) + list(names.joints)
            guess = did_you_mean(name, known)
            msg = f"unknown node name '{name}' in robot {robot.name}"
            if guess is not None:
                msg += f"; did you mean '{guess}'?"
            elif not known:
                msg += " (no node has a name: give names with `name \"...\"` or `body \"...\"`)"
            raise self.err(tok, msg)
        return nid

    # -- constraints
    def constraint(self, robot: Robot, doc: Document, names: Names, it: Constraint) -> None:
        kw = it.kw
        refs = [x for x in it.items if isinstance(x, NodeRef)]
        kinds = [x for x in it.items if isinstance(x, Setting)]
        sensors = [x for x in it.items if not isinstance(x, (NodeRef, Setting))]
        line = self.where(kw)
        defined = set(robot.links) | set(robot.frames) | {0}
        if sensors:
            if len(sensors) > 1:
                raise self.err(sensors[1].kw, "duplicate 'sensor' list in constraint")
            if kinds:
                raise self.err(kinds[0].kw, "'kind' applies to loop constraints, not to sensor constraints")
            if len(refs) != 1:
                raise self.err(kw, f"a sensor constraint names exactly one link or frame, this one names {len(refs)}")
            ref = refs[0]
            nid = self.ref(ref.ref, robot, names, f"{ref.kw} id")
            if nid not in defined:
                raise self.err(ref.ref, f"sensor constraint: {ref.kw} {nid} is not defined in robot {robot.name}")
            toks = sensors[0].ids
            if not toks:
                raise self.err(sensors[0].kw, "empty sensor list: give at least one sensor (0 = free)")
            ids = []
            for tok in toks:
                sid = self.integer(tok, "sensor number", 0)
                if sid != 0 and sid not in doc.sensors:
                    raise self.err(tok, f"sensor constraint: sensor {sid} is not declared "
                                        f"(declare it with a top-level 'sensor {sid} {{ ... }}'; 0 = free)")
                ids.append(sid)
            robot.sensor_constraints.append(SensorConstraint(node=nid, sensors=tuple(ids), line=line))
            return
        if len(refs) != 2:
            raise self.err(kw, f"a loop constraint names exactly two links or frames, this one names {len(refs)}")
        if len(kinds) > 1:
            raise self.err(kinds[1].kw, "duplicate 'kind' in constraint")
        kind = "rigid"
        if kinds:
            k = str(kinds[0].value)
            if k not in LOOP_KINDS:
                guess = did_you_mean(k, LOOP_KINDS)
                raise self.err(kinds[0].value, f"unknown loop kind '{k}'"
                               + (f"; did you mean '{guess}'?" if guess else "")
                               + f" (one of {', '.join(LOOP_KINDS)})")
            kind = k
        ab = [self.ref(r.ref, robot, names, f"{r.kw} id") for r in refs]
        missing = [(str(r.kw), n) for r, n in zip(refs, ab) if n not in defined]
        if missing:
            if len(missing) == 2 and missing[0][1] != missing[1][1]:
                (ka, na), (kb, nb) = missing
                both = f"{ka}s {na} and {nb}" if ka == kb else f"{ka} {na} and {kb} {nb}"
                msg = f"loop constraint: {both} are not defined in robot {robot.name}"
            else:
                msg = f"loop constraint: {missing[0][0]} {missing[0][1]} is not defined in robot {robot.name}"
            raise self.err(kw, msg)
        a, b = ab
        if a == b:
            raise self.err(kw, f"loop constraint between node {a} and itself")
        chain = loop_joints(robot, a, b)
        if not any(robot.node(n).movable for n in chain):
            anc = a if a in ancestors(robot, b) else (b if b in ancestors(robot, a) else None)
            what = (f"{anc} is an ancestor of {b if anc == a else a} with no movable joint between"
                    if anc is not None else f"the path between {a} and {b} has no movable joint")
            raise self.err(kw, f"no loop: {what}, so the constraint closes nothing")
        robot.loops.append(LoopConstraint(a=a, b=b, kind=kind, line=line))

    # -- mimic joints
    def mimic(self, robot: Robot, names: Names, link: Link, block: MimicBlock) -> None:
        """`mimic { link J multiplier M offset O }`: link = M * J + O (O in the link's units)."""
        what = f"link {link.id}"
        refs = [x for x in block.items if isinstance(x, NodeRef)]
        settings: dict[str, Setting] = {}
        for s in block.items:
            if isinstance(s, Setting):
                k = str(s.kw)
                if k in settings:
                    raise self.err(s.kw, f"duplicate '{k}' in the mimic of {what}")
                settings[k] = s
        if not refs:
            raise self.err(block.kw, f"the mimic of {what} names no master joint: give 'link J'")
        if len(refs) > 1:
            raise self.err(refs[1].kw, f"the mimic of {what} names more than one master joint")
        if not link.movable:
            raise self.err(block.kw, f"{what} is fixed and cannot mimic a joint")
        if link.actuated:
            raise self.err(block.kw, f"{what} is actuated and has a mimic: a mimic joint is driven by its "
                                     f"master, so it cannot be actuated (make the master actuated instead)")
        ref = refs[0]
        master = self.ref(ref.ref, robot, names, "mimic master id")
        if master == link.id:
            raise self.err(ref.ref, f"{what} cannot mimic itself")
        if master not in robot.links:
            if master == 0 or master in robot.frames:
                kind = "the base" if master == 0 else f"frame {master}"
                raise self.err(ref.ref, f"the mimic of {what} names {kind}: a mimic follows a movable link")
            raise self.err(ref.ref, f"the mimic of {what}: link {master} is not defined in robot {robot.name}")
        m = robot.links[master]
        if not m.movable:
            raise self.err(ref.ref, f"the mimic of {what} names link {master}, which is fixed: a mimic "
                                    f"follows a movable link")
        if m.joint != link.joint:
            raise self.err(ref.ref, f"{what} is {link.joint} and cannot mimic link {master}, which is "
                                    f"{m.joint} (a mimic joint and its master are of the same type)")
        mult = 1.0
        if "multiplier" in settings:
            mult = self.number(settings["multiplier"].value, f"mimic multiplier of {what}")
        offset = 0.0
        if "offset" in settings:
            unit = "deg" if link.joint == "revolute" else "mm"
            offset = self.number(settings["offset"].value, f"mimic offset of {what}", unit)
        link.mimic = Mimic(master=master, multiplier=mult, offset=offset, line=self.where(block.kw))

    def check_mimic_chains(self, robot: Robot, nodes: dict) -> None:
        """A mimic may follow a mimic, but the chain must end at a free joint (no loop)."""
        done: set[int] = set()
        for start, link in robot.links.items():
            walk: list[int] = []
            n = start
            while n not in done and n in robot.links and robot.links[n].mimic is not None:
                if n in walk:
                    cyc = walk[walk.index(n):]
                    chain = " -> ".join(str(c) for c in cyc + [n])
                    entry = nodes.get(cyc[0])
                    tok = entry.mimic.kw if entry is not None and entry.mimic is not None else None
                    msg = (f"mimic loop in robot {robot.name}: {chain} (every mimic chain must end at a "
                           f"joint that mimics nothing)")
                    if tok is None:
                        raise RaffError(msg, self.t.source, robot.line, 1, self.t.display_text())
                    raise self.err(tok, msg)
                walk.append(n)
                n = robot.links[n].mimic.master
            done.update(walk)

    # -- collision pairs
    def allow_collision(self, robot: Robot, names: Names, it: AllowCollision) -> None:
        """`allow_collision A B`: the pair of nodes A, B is never checked for self-collision."""
        defined = set(robot.links) | set(robot.frames) | {0}
        pair = []
        for tok in (it.a, it.b):
            nid = self.ref(tok, robot, names, "allow_collision node id")
            if nid not in defined:
                raise self.err(tok, f"allow_collision: node {nid} is not defined in robot {robot.name}")
            pair.append(nid)
        a, b = pair
        if a == b:
            raise self.err(it.kw, f"allow_collision between node {a} and itself")
        for x, y in robot.allowed_collisions:
            if {x, y} == {a, b}:
                raise self.err(it.kw, f"duplicate allow_collision {a} {b} in robot {robot.name}")
        robot.allowed_collisions.append((a, b))

    # -- urdf include
    def merge_urdf(self, robot: Robot, kw) -> None:
        """Fill the robot's tree from its URDF (`cinegen_app.urdf.include.merge_urdf_tree`)."""
        path = robot.urdf
        try:
            found = path.is_file()
        except (OSError, ValueError):
            found = False
        if not found:
            raise self.err(kw, f"urdf file not found: {path}")
        try:
            from ..urdf.include import merge_urdf_tree
        except ImportError as e:
            raise self.err(kw, f"robot {robot.name} cannot take its tree from {path}: URDF support is not "
                               f"available ({e})") from None
        try:
            merge_urdf_tree(robot, path, self.where(kw))
        except RaffError as e:
            loc = f"{e.source}:{e.line}:{e.column}: " if e.line else f"{e.source}: "
            raise self.err(kw, f"in urdf {path}: {loc}{e.message}") from None
        except Exception as e:  # noqa: BLE001 - nothing but RaffError leaves the parser
            raise self.err(kw, f"in urdf {path}: {type(e).__name__}: {e}") from None
        problem = tree_problem(robot)
        if problem is not None:
            raise self.err(kw, f"the tree read from urdf {path} is inconsistent: {problem}")


def tree_problem(robot: Robot) -> str | None:
    """What is wrong with a tree filled from outside the file (a URDF), or None."""
    nodes = {**robot.links, **robot.frames}
    for nid, node in nodes.items():
        if nid <= 0 or node.id != nid:
            return f"node key {nid} holds node id {node.id} (ids are positive and match their key)"
        if node.pred != 0 and node.pred not in nodes:
            return f"node {nid} hangs on node {node.pred}, which does not exist"
    if set(robot.links) & set(robot.frames):
        return f"ids {sorted(set(robot.links) & set(robot.frames))} are both links and frames"
    for start in nodes:
        seen, n = set(), start
        while n != 0:
            if n in seen:
                return f"node {start} is on a pred cycle"
            seen.add(n)
            n = nodes[n].pred
    for link in robot.links.values():
        m = link.mimic
        if m is not None and (m.master not in robot.links or not robot.links[m.master].movable):
            return f"link {link.id} mimics node {m.master}, which is not a movable link"
    return None


def ancestors(robot: Robot, n: int) -> list[int]:
    """Nodes strictly above n, nearest first, ending with 0 (empty for the base)."""
    out = []
    while n != 0:
        n = robot.pred_of(n)
        out.append(n)
    return out


def loop_joints(robot: Robot, a: int, b: int) -> list[int]:
    """The nodes whose joints form the loop a ... common ancestor ... b."""
    up_a = [a] + ancestors(robot, a)
    up_b = [b] + ancestors(robot, b)
    common = set(up_a) & set(up_b)
    lca = next(n for n in up_a if n in common)
    return [n for n in up_a[:up_a.index(lca)]] + [n for n in up_b[:up_b.index(lca)]]
