"""write_raff -> parse_raff gives back an equal model; write is a fixed point.

Truth: dataclass equality of the model (a written file parses back to an equal model),
for hand-picked, random, and library (robots/*.raff) documents.
"""

import math
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from cinegen_app import (Base, Document, Frame, Link, LoopConstraint, Robot, SensorConstraint, SensorSpec,
                         load_raff, parse_raff, write_raff)
from cinegen_app.model import CollisionShape, Mimic, Obstacle
from cinegen_app.raff.writer import format_si

ROOT = Path(__file__).resolve().parents[2]
DATA = Path(__file__).parent / "data"

lengths = st.floats(-999.0, 999.0, allow_nan=False)  # m: within the parser's 1e6 mm bound
angles = st.floats(-1700.0, 1700.0, allow_nan=False)  # rad: within the 1e5 deg bound
colors = st.none() | st.tuples(*[st.integers(0, 255)] * 3)
scales = st.just(0.001) | st.floats(1e-9, 1000.0)
text = st.text(st.characters(blacklist_characters="\r\n", blacklist_categories=("Cs",)), max_size=12)
idents = st.from_regex(r"[A-Za-z_][A-Za-z0-9_.\-]{0,8}", fullmatch=True)
names = st.text(st.characters(blacklist_characters="\r\n\x00", blacklist_categories=("Cs",)), min_size=1, max_size=8)
points = st.tuples(lengths, lengths, lengths)
radii = st.floats(1e-6, 999.0)
speeds = st.floats(1e-6, 999.0)


@st.composite
def shapes(draw):
    out = []
    for kind in draw(st.lists(st.sampled_from(["capsule", "sphere"]), max_size=3)):
        p1 = draw(points)
        out.append(CollisionShape(kind, p1, draw(points) if kind == "capsule" else p1, draw(radii)))
    return out


@st.composite
def obstacles(draw, used: set):
    out = []
    for oid in draw(st.lists(st.integers(1, 10**6).filter(lambda i: i not in used), unique=True, max_size=2)):
        used.add(oid)
        kind = draw(st.sampled_from(["box", "sphere", "capsule"]))
        size = {"box": (draw(radii), draw(radii), draw(radii)), "sphere": (draw(radii),),
                "capsule": (draw(st.just(0.0) | radii), draw(radii))}[kind]
        xyz = draw(st.just((0.0, 0.0, 0.0)) | points)
        rpy = draw(st.just((0.0, 0.0, 0.0)) | st.tuples(angles, angles, angles))
        out.append(Obstacle(oid, kind, size, xyz, rpy))
    return out


@given(st.floats(-1e3, 1e3, allow_nan=False), st.sampled_from(["mm", "deg"]))
@settings(max_examples=500)
def test_format_si_round_trips_every_float(x, unit):
    """format_si(x) converts back to exactly x (the parser's to_si is the inverse)."""
    from cinegen_app.raff.units import to_si
    assert to_si(format_si(x, unit), unit) == x


def test_format_si_reads_like_the_file():
    """Common values are written as the numbers a person would type."""
    assert format_si(math.pi / 2, "deg") == "90.0"
    assert format_si(1.5, "mm") == "1500.0"
    assert format_si(math.radians(211.21), "deg") == "211.21"
    assert format_si(-0.085, "mm") == "-85.0"


@st.composite
def documents(draw):
    sensors = {}
    for sid in draw(st.lists(st.integers(1, 30), unique=True, max_size=3)):
        t, r = draw(st.tuples(st.integers(0, 3), st.integers(0, 3)).filter(lambda v: v != (0, 0)))
        port = draw(st.none() | text)
        sensors[sid] = SensorSpec(id=sid, port=port, translation=t, rotation=r,
                                  device=draw(st.sampled_from(["spaceball", "magellan", "gizmo"])),
                                  baud=draw(st.none() | st.integers(1, 10_000_000)))
    robots = {}
    used_obstacles: set[int] = set()
    for name in draw(st.lists(idents | text, unique=True, min_size=1, max_size=3)):
        node_names: set[str] = set()
        joint_names: set[str] = set()

        def unique_name(taken: set):
            n = draw(st.none() | names)
            if n is None or n in taken:
                return None
            taken.add(n)
            return n

        path = draw(st.none() | st.just(Path("/models") / "robot x"))
        folder = path if path is not None else Path("/elsewhere")

        def files():
            return draw(st.lists(st.sampled_from(["a.stl", "sub/b.obj", "c d.nff"]), max_size=2).map(
                lambda xs: [folder / x for x in xs]))

        base = Base(filenames=files(), color=draw(colors), mesh_scale=draw(scales), name=unique_name(node_names),
                    collision=draw(shapes()))
        ids = draw(st.lists(st.integers(1, 10**6), unique=True, max_size=8))
        links, frames, nodes = {}, {}, [0]
        for nid in ids:
            pred = draw(st.sampled_from(nodes))
            common = dict(id=nid, pred=pred, gamma=draw(angles), epsilon=draw(lengths), alpha=draw(angles),
                          d=draw(lengths), theta=draw(angles), r=draw(lengths), filenames=files(),
                          color=draw(colors), mesh_scale=draw(scales), collision=draw(shapes()))
            if draw(st.booleans()):
                joint = draw(st.sampled_from(["revolute", "prismatic", "fixed"]))
                limits = None
                if joint != "fixed" and draw(st.booleans()):
                    lo, hi = sorted(draw(st.tuples(angles if joint == "revolute" else lengths,
                                                   angles if joint == "revolute" else lengths)))
                    limits = (lo, hi)
                    var = "theta" if joint == "revolute" else "r"
                    common[var] = min(max(common[var], lo), hi)
                link = Link(joint=joint, limits=limits, actuated=joint != "fixed" and draw(st.booleans()),
                            name=unique_name(joint_names), node_name=unique_name(node_names), **common)
                if joint != "fixed":
                    link.velocity = draw(st.none() | speeds)
                    link.acceleration = draw(st.none() | speeds)
                    masters = [m for m in links.values() if m.joint == joint]
                    if masters and not link.actuated and draw(st.booleans()):
                        offset = draw(angles if joint == "revolute" else lengths)
                        link.mimic = Mimic(draw(st.sampled_from(masters)).id, draw(st.floats(-1e3, 1e3)), offset)
                links[nid] = link
            else:
                frames[nid] = Frame(name=unique_name(node_names), **common)
            nodes.append(nid)
        robot = Robot(name=name, path=path, base=base, links=links, frames=frames,
                      obstacles=draw(obstacles(used_obstacles)))
        for a, b in draw(st.lists(st.tuples(st.sampled_from(nodes), st.sampled_from(nodes)), max_size=3)):
            if a != b and not any({a, b} == {x, y} for x, y in robot.allowed_collisions):
                robot.allowed_collisions.append((a, b))
        # loops only where the path between the two nodes has a movable joint
        for a, b in draw(st.lists(st.tuples(st.sampled_from(nodes), st.sampled_from(nodes)), max_size=3)):
            up = lambda n: [n] + ([] if n == 0 else up(robot.node(n).pred))  # noqa: E731
            ua, ub = up(a), up(b)
            chain = [n for n in ua if n not in ub] + [n for n in ub if n not in ua]
            if a != b and any(n in links and links[n].joint != "fixed" for n in chain):
                robot.loops.append(LoopConstraint(a, b, draw(st.sampled_from(["rigid", "revolute", "spherical"]))))
        for n in draw(st.lists(st.sampled_from(nodes), max_size=2)):
            sens = draw(st.lists(st.sampled_from([0] + list(sensors)), min_size=1, max_size=3))
            robot.sensor_constraints.append(SensorConstraint(n, tuple(sens)))
        robots[name] = robot
    return Document(name=draw(idents | text), robots=robots, sensors=sensors,
                    obstacles=draw(obstacles(used_obstacles)))


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(documents())
def test_random_documents_round_trip(doc):
    text = write_raff(doc)
    back = parse_raff(text, base_dir="/nonexistent")
    assert back == doc
    assert write_raff(back) == text


def test_figure6_and_extensions_round_trip():
    for f in ("figure6.raff",):
        doc = load_raff(DATA / f)
        text = write_raff(doc)
        assert parse_raff(text) == doc
        assert write_raff(parse_raff(text)) == text


LIBRARY = sorted((ROOT / "robots").glob("*.raff"))


@pytest.mark.parametrize("path", LIBRARY, ids=[p.name for p in LIBRARY])
def test_library_robots_round_trip(path):
    """Every robot file in robots/ (written by another helper) survives write -> parse."""
    doc = load_raff(path)
    text = write_raff(doc)
    assert parse_raff(text, base_dir=path.parent) == doc
    assert write_raff(parse_raff(text, base_dir=path.parent)) == text
