"""Read URDF (and xacro) text into checked plain records, every problem a RaffError naming file:line and element.

The XML is parsed by lxml (which keeps each element's line); the records below keep only what
CINEGEN uses: links with their visuals and collision shapes, joints with origin, axis, limits
and mimic, robot-level materials and the joints named by transmissions. The tree is checked
here (unknown links, two roots, cycles, mimic references and loops), so the converter only
meets well-formed trees. xacro files are expanded first (`expand.py`).

Files are read as ROS reads them (urdfdom): a fixed joint's `<axis>` and `<limit>` are not read;
what ROS tools load but CINEGEN cannot take as written (a moving joint with a zero axis, a limit
of +-1e16 meaning "none", a mimic of an unknown or fixed joint, a mimic loop) is a warning
`file:line: warning: <element>: ...` in `UrdfModel.warnings`, saying what it became; an error is
kept for what gives no meaningful robot.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path

from lxml import etree

from ..errors import RaffError
from .expand import expand_xacro, expand_xacro_files  # expand_xacro re-exported: it is public here

__all__ = ["UrdfModel", "UrdfLink", "UrdfJoint", "UrdfGeometry", "Mimic", "parse_urdf", "read_urdf",
           "expand_xacro", "MAX_LENGTH", "MAX_NUMBER"]

#: Lengths (m) beyond this are refused as absurd (10 km).
MAX_LENGTH = 1e4
#: Any other number beyond this is refused as absurd.
MAX_NUMBER = 1e6

JOINT_TYPES = ("revolute", "continuous", "prismatic", "fixed", "floating", "planar")


@dataclass
class UrdfGeometry:
    """A `<visual>` or `<collision>`: kind mesh/box/cylinder/sphere, its placement and look."""

    kind: str
    filename: str | None = None  # URI as written (mesh)
    size: tuple[float, ...] = ()  # box (sx, sy, sz); cylinder (radius, length); sphere (radius,)
    scale: tuple[float, float, float] = (1.0, 1.0, 1.0)
    xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rgba: tuple[float, float, float, float] | None = None
    material: str | None = None  # name of a robot-level material, resolved by the converter
    line: int = 0


@dataclass
class UrdfLink:
    name: str
    visuals: list[UrdfGeometry] = field(default_factory=list)
    collisions: list[UrdfGeometry] = field(default_factory=list)
    line: int = 0


@dataclass
class Mimic:
    joint: str
    multiplier: float = 1.0
    offset: float = 0.0
    line: int = 0


@dataclass
class UrdfJoint:
    name: str
    type: str
    parent: str
    child: str
    xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)
    axis: tuple[float, float, float] = (1.0, 0.0, 0.0)  # URDF default when <axis> is absent
    lower: float | None = None
    upper: float | None = None
    velocity: float | None = None
    mimic: Mimic | None = None
    line: int = 0
    unlimited: bool = False  # its <limit> said "no limit" (a bound beyond MAX_NUMBER, already warned)


@dataclass
class UrdfModel:
    name: str
    source: str
    folder: Path
    text: str
    links: dict[str, UrdfLink] = field(default_factory=dict)  # file order
    joints: list[UrdfJoint] = field(default_factory=list)  # file order
    materials: dict[str, tuple[float, float, float, float]] = field(default_factory=dict)
    transmitted: set[str] = field(default_factory=set)  # joints named by <transmission>
    root: str = ""
    warnings: list[str] = field(default_factory=list)
    xacro_files: list[str] = field(default_factory=list)  # the files a xacro text was expanded from

    def joint_of_child(self) -> dict[str, UrdfJoint]:
        return {j.child: j for j in self.joints}

    def children(self) -> dict[str, list[UrdfJoint]]:
        out: dict[str, list[UrdfJoint]] = {}
        for j in self.joints:
            out.setdefault(j.parent, []).append(j)
        return out


class _Reader:
    def __init__(self, text: str, source: str):
        self.text = text
        self.source = source
        self.lines = text.splitlines()

    def error(self, el, message: str) -> RaffError:
        line = int(getattr(el, "sourceline", 0) or 0)
        col = 0
        if 0 < line <= len(self.lines):
            col = self.lines[line - 1].find("<" + _tag(el)) + 1
        return RaffError(f"{_label(el)}: {message}", self.source, line, col, self.text)

    def loc(self, el) -> str:
        return f"{self.source}:{int(getattr(el, 'sourceline', 0) or 0)}"

    def attr(self, el, name: str, required: bool = True) -> str | None:
        v = el.get(name)
        if v is None and required:
            raise self.error(el, f"missing attribute {name!r}")
        return v

    def numbers(self, el, name: str, count: int | tuple[int, ...], default=None, bound: float = MAX_NUMBER,
                positive: bool = False) -> tuple[float, ...] | None:
        raw = el.get(name)
        if raw is None:
            return default
        parts = raw.split()
        counts = (count,) if isinstance(count, int) else count
        if len(parts) not in counts:
            want = " or ".join(str(c) for c in counts)
            raise self.error(el, f"attribute {name}={raw!r}: expected {want} number(s), got {len(parts)}")
        out = []
        for p in parts:
            try:
                x = float(p)
            except ValueError:
                raise self.error(el, f"attribute {name}={raw!r}: {p!r} is not a number") from None
            if not math.isfinite(x):
                raise self.error(el, f"attribute {name}={raw!r}: {p!r} is not a finite number")
            if abs(x) > bound:
                raise self.error(el, f"attribute {name}={raw!r}: {p} is absurd (beyond {bound:g})")
            if positive and x < 0:
                raise self.error(el, f"attribute {name}={raw!r}: {p} must not be negative")
            out.append(x)
        return tuple(out)

    def number(self, el, name: str, default=None, bound: float = MAX_NUMBER, positive: bool = False):
        v = self.numbers(el, name, 1, None, bound, positive)
        return default if v is None else v[0]

    def origin(self, parent) -> tuple[tuple, tuple]:
        o = _child(parent, "origin")
        if o is None:
            return (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
        return (self.numbers(o, "xyz", 3, (0.0, 0.0, 0.0), MAX_LENGTH),
                self.numbers(o, "rpy", 3, (0.0, 0.0, 0.0)))

    # -- elements ----------------------------------------------------------------------------
    def color(self, el) -> tuple[float, float, float, float] | None:
        c = _child(el, "color")
        if c is None:
            return None
        rgba = self.numbers(c, "rgba", (3, 4))
        if rgba is None:
            raise self.error(c, "missing attribute 'rgba'")
        if len(rgba) == 3:
            rgba = rgba + (1.0,)
        if not all(0.0 <= v <= 1.0 for v in rgba):
            raise self.error(c, f"rgba {rgba}: each value must be within 0..1")
        return rgba  # type: ignore[return-value]

    def geometry(self, el, link: str, what: str, warnings: list[str]) -> UrdfGeometry | None:
        xyz, rpy = self.origin(el)
        g = _child(el, "geometry")
        if g is None:
            raise self.error(el, f"link {link!r}: <{what}> without <geometry>")
        shapes = [c for c in g if isinstance(c.tag, str)]
        if not shapes:
            raise self.error(g, f"link {link!r}: empty <geometry>")
        s = shapes[0]
        kind = _tag(s)
        out = UrdfGeometry(kind=kind, xyz=xyz, rpy=rpy, line=int(s.sourceline or 0))
        if kind == "mesh":
            out.filename = self.attr(s, "filename")
            sc = self.numbers(s, "scale", (1, 3), (1.0, 1.0, 1.0))
            out.scale = (sc * 3) if len(sc) == 1 else sc  # type: ignore[assignment]
            if any(v == 0.0 for v in out.scale):
                raise self.error(s, f"link {link!r}: scale {out.scale} has a zero factor")
        elif kind == "box":
            size = self.numbers(s, "size", 3, None, MAX_LENGTH, positive=True)
            if size is None:
                raise self.error(s, f"link {link!r}: <box> needs size=\"x y z\"")
            out.size = size
        elif kind in ("cylinder", "capsule"):
            r = self.number(s, "radius", None, MAX_LENGTH, positive=True)
            length = self.number(s, "length", None, MAX_LENGTH, positive=True)
            if r is None or length is None:
                raise self.error(s, f"link {link!r}: <{kind}> needs radius and length")
            out.size = (r, length)
        elif kind == "sphere":
            r = self.number(s, "radius", None, MAX_LENGTH, positive=True)
            if r is None:
                raise self.error(s, f"link {link!r}: <sphere> needs a radius")
            out.size = (r,)
        else:
            warnings.append(f"{self.loc(s)}: warning: link {link!r}: <{kind}> geometry is not supported; skipped")
            return None
        m = _child(el, "material")
        if m is not None:
            out.material = m.get("name")
            out.rgba = self.color(m)
        return out

    def link(self, el, warnings: list[str]) -> UrdfLink:
        name = self.attr(el, "name")
        out = UrdfLink(name=name, line=int(el.sourceline or 0))
        for c in el:
            if not isinstance(c.tag, str):
                continue
            tag = _tag(c)
            if tag == "visual":
                g = self.geometry(c, name, "visual", warnings)
                if g is not None:
                    out.visuals.append(g)
            elif tag == "collision":
                g = self.geometry(c, name, "collision", warnings)
                if g is not None:
                    out.collisions.append(g)
        return out

    def warning(self, el, message: str) -> str:
        """A warning line `file:line: warning: <element>: message` (the loader's warnings list)."""
        return f"{self.loc(el)}: warning: {_label(el)}: {message}"

    def joint(self, el, warnings: list[str]) -> UrdfJoint:
        name = self.attr(el, "name")
        jtype = self.attr(el, "type")
        if jtype not in JOINT_TYPES:
            raise self.error(el, f"unknown joint type {jtype!r} (expected one of {', '.join(JOINT_TYPES)})")
        parent = _child(el, "parent")
        child = _child(el, "child")
        if parent is None or child is None:
            raise self.error(el, "a joint needs <parent link=...> and <child link=...>")
        xyz, rpy = self.origin(el)
        out = UrdfJoint(name=name, type=jtype, parent=self.attr(parent, "link"), child=self.attr(child, "link"),
                        xyz=xyz, rpy=rpy, line=int(el.sourceline or 0))
        if jtype in ("fixed", "floating"):  # the URDF spec (and urdfdom) read no axis nor limits here
            return self.mimic(el, out)
        ax = _child(el, "axis")
        if ax is not None:
            axis = self.numbers(ax, "xyz", 3, (1.0, 0.0, 0.0))
            if math.sqrt(sum(v * v for v in axis)) < 1e-9:
                # urdfdom reads it; no direction means no motion: the joint is kept, as fixed
                warnings.append(self.warning(ax, f"joint {name!r}: {jtype} joint with axis {axis}, which has no "
                                                 "direction: taken as a fixed joint"))
                out.type = "fixed"
                return self.mimic(el, out)
            out.axis = axis  # type: ignore[assignment]
        lim = _child(el, "limit")
        if lim is not None:
            bound = MAX_LENGTH if jtype == "prismatic" else MAX_NUMBER
            out.lower = self.limit(lim, "lower", bound, name, out, warnings)
            out.upper = self.limit(lim, "upper", bound, name, out, warnings)
            if out.unlimited:
                out.lower = out.upper = None
            out.velocity = self.number(lim, "velocity", None, math.inf, positive=True)
            if out.velocity is not None and out.velocity > MAX_NUMBER:
                warnings.append(self.warning(lim, f"joint {name!r}: velocity {out.velocity:g} is beyond "
                                                  f"{MAX_NUMBER:g}: taken as no velocity limit"))
                out.velocity = None
            if jtype in ("revolute", "prismatic") and not out.unlimited:
                lo = 0.0 if out.lower is None else out.lower
                hi = 0.0 if out.upper is None else out.upper
                if lo > hi:
                    raise self.error(lim, f"joint {name!r}: lower limit {lo} > upper limit {hi}")
        return self.mimic(el, out)

    def limit(self, lim, attr: str, bound: float, name: str, joint: "UrdfJoint", warnings: list[str]):
        """One bound of a `<limit>`; one beyond `bound` (or infinite, e.g. `-1e+16`, which files
        write for "no limit") makes the joint unlimited, with a warning."""
        raw = lim.get(attr)
        if raw is None:
            return None
        try:
            x = float(raw.strip())
        except ValueError:
            raise self.error(lim, f"attribute {attr}={raw!r}: {raw!r} is not a number") from None
        if math.isnan(x):
            raise self.error(lim, f"attribute {attr}={raw!r}: {raw!r} is not a finite number")
        if abs(x) > bound:
            if not joint.unlimited:
                warnings.append(self.warning(lim, f"joint {name!r}: {attr}={raw!r} is beyond {bound:g}: "
                                                  "taken as no limit (the joint is unlimited)"))
            joint.unlimited = True
            return None
        return x

    def mimic(self, el, out: "UrdfJoint") -> "UrdfJoint":
        mim = _child(el, "mimic")
        if mim is not None:
            out.mimic = Mimic(joint=self.attr(mim, "joint"), multiplier=self.number(mim, "multiplier", 1.0),
                              offset=self.number(mim, "offset", 0.0), line=int(mim.sourceline or 0))
        return out


def _tag(el) -> str:
    return etree.QName(el).localname if isinstance(el.tag, str) else "#comment"


def _label(el) -> str:
    name = el.get("name")
    return f"<{_tag(el)} name=\"{name}\">" if name is not None else f"<{_tag(el)}>"


def _child(el, tag: str):
    for c in el:
        if isinstance(c.tag, str) and _tag(c) == tag:
            return c
    return None


def parse_urdf(text: str | bytes, source: str = "<string>", folder: str | os.PathLike | None = None) -> UrdfModel:
    """Parse and check URDF text. Raises RaffError (file:line, element, what is wrong)."""
    data = text.encode("utf-8") if isinstance(text, str) else text
    shown = data.decode("utf-8", errors="replace")
    parser = etree.XMLParser(remove_blank_text=False, resolve_entities=False, no_network=True, huge_tree=False)
    try:
        root = etree.fromstring(data, parser)
    except etree.XMLSyntaxError as e:
        line, col = (e.position if e.position else (e.lineno or 0, 0))
        msg = str(e.msg or e).split(", line ")[0]
        raise RaffError(f"malformed XML: {msg}", source, int(line or 0), int(col or 0) + 1, shown) from None
    except ValueError as e:  # e.g. an encoding declaration lxml refuses
        raise RaffError(f"malformed XML: {e}", source, 0, 0) from None
    rd = _Reader(shown, source)
    if _tag(root) != "robot":
        raise rd.error(root, "the root element of a URDF file must be <robot>")
    model = UrdfModel(name=root.get("name") or Path(source).stem, source=source,
                      folder=Path(folder) if folder is not None else Path(source).resolve().parent, text=shown)
    joint_els: dict[str, object] = {}
    link_els: dict[str, object] = {}
    for el in root:
        if not isinstance(el.tag, str):
            continue
        tag = _tag(el)
        if tag == "link":
            link = rd.link(el, model.warnings)
            if link.name in model.links:
                raise rd.error(el, f"link {link.name!r} is defined twice (first at line {model.links[link.name].line})")
            model.links[link.name] = link
            link_els[link.name] = el
        elif tag == "joint":
            j = rd.joint(el, model.warnings)
            if j.name in joint_els:
                raise rd.error(el, f"joint {j.name!r} is defined twice")
            joint_els[j.name] = el
            model.joints.append(j)
        elif tag == "material":
            name = rd.attr(el, "name")
            rgba = rd.color(el)
            if rgba is not None:
                model.materials[name] = rgba
        elif tag == "transmission":
            for c in el.iter():
                if isinstance(c.tag, str) and _tag(c) == "joint" and c.get("name"):
                    model.transmitted.add(c.get("name"))
    if not model.links:
        raise rd.error(root, "the robot has no <link>")
    for link in model.links.values():  # a material defined in one visual may be named by others
        for g in link.visuals:
            if g.material and g.rgba is not None:
                model.materials.setdefault(g.material, g.rgba)
    _check_tree(model, rd, joint_els, link_els)
    return model


def _check_tree(model: UrdfModel, rd: _Reader, joint_els: dict, link_els: dict) -> None:
    parent_of: dict[str, UrdfJoint] = {}
    for j in model.joints:
        el = joint_els[j.name]
        for role, link in (("parent", j.parent), ("child", j.child)):
            if link not in model.links:
                raise rd.error(el, f"{role} link {link!r} is not defined")
        if j.parent == j.child:
            raise rd.error(el, f"link {j.child!r} is its own parent (a cycle)")
        if j.child in parent_of:
            first = parent_of[j.child]
            raise rd.error(el, f"link {j.child!r} is already the child of joint {first.name!r} "
                               f"(line {first.line}): a link has one parent (a cycle, or a closed loop: "
                               "cut it and close it with a RAFF constraint)")
        parent_of[j.child] = j
    roots = [name for name in model.links if name not in parent_of]
    if not roots:
        j = model.joints[0]
        raise rd.error(joint_els[j.name], "every link is the child of a joint: the tree has a cycle and no root")
    if len(roots) > 1:
        raise rd.error(link_els[roots[1]], f"link {roots[1]!r} is a second root (the first is {roots[0]!r}): "
                                           "every link but one must be the child of a joint")
    model.root = roots[0]
    # with one parent per link and one root, unreachable links lie on a cycle
    children = model.children()
    seen = {model.root}
    stack = [model.root]
    while stack:
        for j in children.get(stack.pop(), []):
            seen.add(j.child)
            stack.append(j.child)
    for j in model.joints:
        if j.child not in seen:
            raise rd.error(joint_els[j.name], f"joint {j.name!r} lies on a cycle (link {j.child!r} "
                                              f"cannot be reached from the root {model.root!r})")
    for j in model.joints:
        if j.type in ("floating", "planar") and not (j.type == "floating" and j.parent == model.root):
            raise rd.error(joint_els[j.name], f"joint {j.name!r}: {j.type} joints are not supported "
                                              "(CINEGEN robots have revolute, continuous, prismatic and fixed joints)")
    by_name = {j.name: j for j in model.joints}
    for j in model.joints:
        if j.mimic is None:
            continue
        if j.type == "fixed" or j.type == "floating":
            model.warnings.append(f"{model.source}:{j.mimic.line}: warning: joint {j.name!r} is {j.type}: "
                                  "its <mimic> is ignored")
            j.mimic = None
            continue
        where = f"{model.source}:{j.mimic.line}: warning: <mimic joint=\"{j.mimic.joint}\">: joint {j.name!r}"
        if j.mimic.joint not in by_name:  # urdfdom loads it; the joint is left free
            model.warnings.append(f"{where}: no joint of that name: the mimic is ignored (the joint is free)")
            j.mimic = None
            continue
        m = by_name[j.mimic.joint]
        if m.type in ("fixed", "floating"):
            model.warnings.append(f"{where}: the master joint is {m.type}: the mimic is ignored "
                                  "(the joint is free)")
            j.mimic = None
    for j in model.joints:  # mimic chains end at a free joint: a loop is cut at the mimic that closes it
        chain = [j.name]
        cur = j
        while cur.mimic is not None:
            nxt = by_name[cur.mimic.joint]
            if nxt.name in chain:
                model.warnings.append(f"{model.source}:{cur.mimic.line}: warning: <mimic joint=\"{nxt.name}\">: "
                                      f"mimic loop {' -> '.join(chain + [nxt.name])}: the mimic of joint "
                                      f"{cur.name!r} is ignored (the joint is free)")
                cur.mimic = None
                break
            chain.append(nxt.name)
            cur = nxt


def read_urdf(path: str | os.PathLike, xacro_args: dict[str, str] | None = None) -> UrdfModel:
    """Read a .urdf (or .xacro, expanded with `xacro_args`) file."""
    path = Path(path)
    source = str(path)
    if path.suffix.lower() == ".xacro":
        text, files = expand_xacro_files(path, xacro_args)
        model = parse_urdf(text, source + " (xacro-expanded)", folder=path.resolve().parent)
        model.xacro_files = files
        return model
    try:
        data = path.read_bytes()
    except OSError as e:
        raise RaffError(f"cannot read file: {e.strerror or e}", source, 0, 0) from None
    return parse_urdf(data, source, folder=path.resolve().parent)
