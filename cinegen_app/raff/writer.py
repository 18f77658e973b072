"""Document -> RAFF text that parses back to an equal Document.

Numbers: each SI value x is written in file units (mm, degrees) as the shortest
`repr` of a float y near x*1000 or x/DEG for which the parser's own conversion
(`units.to_si`) gives back exactly x; when no such float exists (the float
grid in mm/deg is coarser than in m/rad for some x), a 30-digit decimal is
written, which the parser converts exactly. So parse(write(doc)) == doc for
every Document whose values are within the parser's bounds, and
write(parse(write(doc))) == write(doc).
"""

from __future__ import annotations

import math
import re
from decimal import Context, Decimal
from fractions import Fraction
from pathlib import Path

from ..model import DEFAULT_MESH_SCALE, Document, Frame, Link, Obstacle, Robot
from .lexer import KEYWORDS
from .units import DEG, to_si

__all__ = ["write_raff", "format_si"]

_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_.\-]*")
_CTX = Context(prec=30)


def format_si(x: float, unit: str) -> str:
    """The file-unit text for SI value x (unit 'mm' or 'deg') that converts back to exactly x."""
    x = float(x)
    if x == 0.0:
        return "-0.0" if math.copysign(1.0, x) < 0 else "0.0"
    y = x * 1000.0 if unit == "mm" else x / DEG
    cand = y
    for _ in range(4):  # the answer, when a float has it, is within a few ulps of y
        s = repr(cand)
        if to_si(s, unit) == x:
            return s
        cand = math.nextafter(cand, math.inf if to_si(s, unit) < x else -math.inf)
    down = y
    for _ in range(4):
        down = math.nextafter(down, -math.inf)
        s = repr(down)
        if to_si(s, unit) == x:
            return s
    q = Fraction(x) * 1000 if unit == "mm" else Fraction(x) / Fraction(DEG)
    d = _CTX.divide(Decimal(q.numerator), Decimal(q.denominator))
    s = format(d, "e") if abs(d) < 1e-4 or abs(d) >= 1e16 else format(d, "f")
    if "." not in s.split("e")[0].split("E")[0]:
        s = s.replace("e", ".0e") if "e" in s else s + ".0"
    assert to_si(s, unit) == x, (x, unit, s)
    return s


def _quote(s: str) -> str:
    if "\n" in s or "\r" in s:
        raise ValueError(f"a RAFF string cannot contain a line break: {s!r}")
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _name(s: str) -> str:
    if _NAME.fullmatch(s) and s not in KEYWORDS:
        return s
    return _quote(s)


def _color(c) -> str:
    return "color { %d %d %d }" % tuple(int(v) for v in c)


def _files(files: list[Path], folder: Path | None) -> str:
    out = []
    for f in files:
        p = Path(f)
        if folder is not None:
            try:
                rel = p.relative_to(folder)
                if not str(rel).startswith("~"):  # "~x" would expand to a home folder
                    p = rel
            except ValueError:
                pass
        out.append(_quote(str(p)))
    return "filename { " + " ".join(out) + " }"


def _mm(values) -> str:
    return " ".join(format_si(v, "mm") for v in values)


def _collision(shapes) -> str:
    out = []
    for c in shapes:
        if c.kind == "capsule":
            out.append(f"capsule {{ {_mm(c.p1)} {_mm(c.p2)} {format_si(c.radius, 'mm')} }}")
        else:
            out.append(f"sphere {{ {_mm(c.p1)} {format_si(c.radius, 'mm')} }}")
    return "collision { " + " ".join(out) + " }"


def _extras(node, folder: Path | None, ind: str) -> list[str]:
    lines = []
    if node.name is not None and not isinstance(node, Link):
        lines.append(ind + "name " + _quote(node.name))
    if node.filenames:
        lines.append(ind + _files(node.filenames, folder))
    if node.color is not None:
        lines.append(ind + _color(node.color))
    if node.mesh_scale != DEFAULT_MESH_SCALE:
        lines.append(ind + "scale " + format_si(node.mesh_scale, "mm"))
    if node.collision:
        lines.append(ind + _collision(node.collision))
    return lines


def _number(x: float) -> str:
    """A unitless float, written so that float() reads back exactly x."""
    if not math.isfinite(x):
        raise ValueError(f"a RAFF number must be finite, got {x!r}")
    return repr(float(x))


def _params(node) -> str:
    return ("parameters { theta %s r %s d %s alpha %s gamma %s epsilon %s }" % (
        format_si(node.theta, "deg"), format_si(node.r, "mm"), format_si(node.d, "mm"),
        format_si(node.alpha, "deg"), format_si(node.gamma, "deg"), format_si(node.epsilon, "mm")))


def _link(link: Link, folder: Path | None) -> list[str]:
    out = [f"  link {link.id} {{", "    " + _params(link), f"    type {link.joint}", f"    pred {link.pred}"]
    if link.limits is not None:
        unit = "deg" if link.joint == "revolute" else "mm"
        lo, hi = link.limits
        out.append(f"    limits {{ {format_si(lo, unit)} {format_si(hi, unit)} }}")
    if link.actuated:
        out.append("    actuated")
    if link.name is not None:
        out.append("    name " + _quote(link.name))
    if link.node_name is not None:
        out.append("    body " + _quote(link.node_name))
    unit = "deg" if link.joint == "revolute" else "mm"
    if link.velocity is not None:
        out.append("    velocity " + format_si(link.velocity, unit))
    if link.acceleration is not None:
        out.append("    acceleration " + format_si(link.acceleration, unit))
    if link.mimic is not None:
        m = link.mimic
        out.append(f"    mimic {{ link {m.master} multiplier {_number(m.multiplier)} "
                   f"offset {format_si(m.offset, unit)} }}")
    out += _extras(link, folder, "    ")
    out.append("  }")
    return out


def _frame(frame: Frame, folder: Path | None) -> list[str]:
    out = [f"  frame {frame.id} {{", f"    pred {frame.pred}", "    " + _params(frame)]
    out += _extras(frame, folder, "    ")
    out.append("  }")
    return out


def _obstacle(obs: Obstacle, ind: str) -> str:
    pose = ""
    if any(obs.xyz) or any(obs.rpy):
        pose = f" pose {{ {_mm(obs.xyz)} {' '.join(format_si(v, 'deg') for v in obs.rpy)} }}"
    return f"{ind}obstacle {obs.id} {{ {obs.kind} {{ {_mm(obs.size)} }}{pose} }}"


def _robot(robot: Robot) -> list[str]:
    out = [f"robot {_name(robot.name)} {{"]
    folder = Path(robot.path) if robot.path is not None else None
    if folder is not None:
        out.append(f"  path {_quote(str(folder))}")
    if robot.urdf is not None:  # the tree comes from the URDF: base, links and frames are not written
        out.append(f"  urdf {_quote(str(robot.urdf))}")
    else:
        base = _extras(robot.base, folder, "")
        if base:
            out.append("  base { " + " ".join(base) + " }")
        for link in robot.links.values():
            out += _link(link, folder)
        for frame in robot.frames.values():
            out += _frame(frame, folder)
    for loop in robot.loops:
        out.append(f"  constraint {{ link {loop.a} link {loop.b} kind {loop.kind} }}")
    for sc in robot.sensor_constraints:
        out.append(f"  constraint {{ link {sc.node} sensor ( {' '.join(str(s) for s in sc.sensors)} ) }}")
    for a, b in robot.allowed_collisions:
        out.append(f"  allow_collision {a} {b}")
    for obs in robot.obstacles:
        out.append(_obstacle(obs, "  "))
    out.append("}")
    return out


def write_raff(doc: Document) -> str:
    """RAFF text for `doc` (mm and degrees) that `parse_raff` reads back to an equal Document.

    Graphics paths are written relative to the robot's `path` when inside it, else
    absolute (so they resolve to the same files wherever the text is parsed). A robot
    whose `urdf` is set is written as `urdf "..."` without its base, links and frames
    (parsing takes them from the URDF again); clear `urdf` to write the tree itself.
    """
    out = [f"RAFF {_name(doc.name)}", ""]
    for spec in doc.sensors.values():
        out.append(f"sensor {spec.id} {{")
        if spec.port is not None:
            out.append(f"  port {_quote(spec.port)}")
        out.append(f"  translation {int(spec.translation)}")
        out.append(f"  rotation {int(spec.rotation)}")
        out.append(f"  device {spec.device}")
        if spec.baud is not None:
            out.append(f"  baud {int(spec.baud)}")
        out.append("}")
        out.append("")
    for obs in doc.obstacles:
        out.append(_obstacle(obs, ""))
    if doc.obstacles:
        out.append("")
    for robot in doc.robots.values():
        out += _robot(robot)
        out.append("")
    return "\n".join(out)
