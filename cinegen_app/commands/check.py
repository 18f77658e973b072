"""`cinegen check FILE...`: validate RAFF files and print each robot's structure.

Mobility is joint variables minus *independent* loop equations: the rank of the
loop-closure Jacobian at the assembled home configuration (a planar four-bar cut at
a revolute joint writes 5 equations but only 2 are independent: mobility 1). The
Grübler-style count (6, 5 or 3 equations per rigid, revolute or spherical loop) is
printed beside it. When the mechanism cannot be assembled, that is reported instead.
"""

from __future__ import annotations

import sys

from ..model import Document, Robot
from ..raff.errors import RaffError

LOOP_EQUATIONS = {"rigid": 6, "revolute": 5, "spherical": 3}


def mobility(robot: Robot) -> tuple[int, int, int]:
    """(joint variables, loop equations, their difference) for the Grübler-style count.

    A mimic joint follows its master: it is not a variable of its own."""
    n = sum(1 for link in robot.links.values() if link.movable and link.mimic is None)
    eq = sum(LOOP_EQUATIONS[loop.kind] for loop in robot.loops)
    return n, eq, n - eq


def rank_mobility(robot: Robot) -> tuple[int, int] | str:
    """(independent loop equations, mobility) at the assembled home pose, or why not."""
    from ..kinematics.analysis import mobility as kin_mobility
    from ..kinematics.tree import Kinematics, KinematicsError

    try:
        kin = Kinematics(robot)
        m = kin_mobility(kin, kin.home())
    except KinematicsError as e:
        return f"cannot assemble: {e}"
    return kin.n - m, m


def summary(doc: Document) -> list[str]:
    out = [f"RAFF {doc.name}: {len(doc.robots)} robot(s), {len(doc.sensors)} sensor declaration(s)"
           + (f", {len(doc.obstacles)} shared obstacle(s)" if doc.obstacles else "")]
    for spec in doc.sensors.values():
        port = spec.port if spec.port is not None else "no port"
        out.append(f"  sensor {spec.id}: {spec.device} ({port}), {spec.translation} translation + "
                   f"{spec.rotation} rotation dof" + (f", {spec.baud} baud" if spec.baud else ""))
    for robot in doc.robots.values():
        links = list(robot.links.values())
        rev = sum(1 for x in links if x.joint == "revolute")
        pri = sum(1 for x in links if x.joint == "prismatic")
        act = sum(1 for x in links if x.actuated)
        kinds = {k: sum(1 for lp in robot.loops if lp.kind == k) for k in LOOP_EQUATIONS}
        n, eq, m = mobility(robot)
        out.append(f"robot {robot.name}")
        out.append(f"  links:    {len(links)}")
        out.append(f"  joints:   {rev + pri} (revolute {rev}, prismatic {pri}, actuated {act}; "
                   f"fixed {len(links) - rev - pri})")
        out.append(f"  frames:   {len(robot.frames)}")
        out.append(f"  loops:    {len(robot.loops)} ("
                   + ", ".join(f"{k} {v}" for k, v in kinds.items()) + ")")
        out.append(f"  sensors:  {len(robot.sensor_constraints)} sensor constraint(s)"
                   + "".join(f"; node {robot.name_of(sc.node) or sc.node} follows "
                             f"{' or '.join(map(str, sc.sensors))}" for sc in robot.sensor_constraints))
        ranked = rank_mobility(robot)
        if isinstance(ranked, str):
            out.append(f"  mobility: ? ({ranked}); Grübler count {m} (= {n} - {eq})")
        else:
            r, mob = ranked
            out.append(f"  mobility: {mob} (= {n} joint variables - {r} independent loop equations;"
                       f" Grübler count {m} = {n} - {eq})")
        out += _extensions(robot)
        out += ["  " + line for line in _self_collision(robot)]
    return out


def _self_collision(robot: Robot) -> list[str]:
    """The allowed-collision matrix lines (docs/collision.md); closed-loop robots use fewer
    random samples (each one is first closed by the solver)."""
    from ..collision.acm import summary_lines
    from ..collision.avoid import ACM_SAMPLES, ACM_SAMPLES_LOOPS, loop_closer

    return summary_lines(robot, ACM_SAMPLES_LOOPS if robot.loops else ACM_SAMPLES, closer=loop_closer)


def _extensions(robot: Robot) -> list[str]:
    """Lines for the optional parts of a robot (only those it has)."""
    out = []
    named = [x.joint_name for _, x in sorted(robot.links.items()) if x.movable and x.name]
    if named:  # the joints by name, in q order (a RAFF robot without names has none)
        out.append(f"  joint names: {', '.join(named)}")
    if robot.urdf is not None:
        out.append(f"  urdf:     {robot.urdf}")
    mimics = [x for x in robot.links.values() if x.mimic is not None]
    if mimics:
        def joint(j: int) -> str:
            return robot.links[j].joint_name if robot.links[j].name else f"link {j}"
        out.append("  mimic:    " + "; ".join(f"{joint(x.id)} = {x.mimic.multiplier:g} * {joint(x.mimic.master)}"
                                               + (" + offset" if x.mimic.offset else "") for x in mimics))
    nodes = [robot.base, *robot.links.values(), *robot.frames.values()]
    shapes = sum(len(n.collision) for n in nodes)
    if shapes:
        out.append(f"  collision: {shapes} shape(s) on {sum(1 for n in nodes if n.collision)} node(s)")
    if robot.obstacles:
        kinds = sorted({o.kind for o in robot.obstacles})
        out.append(f"  obstacles: {len(robot.obstacles)} ("
                   + ", ".join(f"{k} {sum(1 for o in robot.obstacles if o.kind == k)}" for k in kinds) + ")")
    if robot.allowed_collisions:
        out.append("  allowed collision pairs: " + ", ".join(f"{a}-{b}" for a, b in robot.allowed_collisions))
    return out


def main(args) -> int:
    from ..raff.parser import load_raff

    return check_files(args.files, load_raff)


def check_files(paths, load) -> int:
    """Load each file with `load(path)` and print "<file>: ok" and its summary, or the error;
    the exit status: 0 when every file loaded, else 1."""
    status = 0
    for path in paths:
        try:
            doc = load(path)
        except RaffError as e:
            print(f"error: {e}", file=sys.stderr)
            status = 1
            continue
        for w in doc.warnings:
            print(w, file=sys.stderr)
        print(f"{path}: ok")
        for line in summary(doc):
            print("  " + line)
    return status


def check_main(args) -> int:
    """`cinegen check FILE...` for RAFF, URDF and xacro files (the RAFF summary for each)."""
    from ..loading import load_robot
    from .convert import xacro_args

    try:
        xargs = xacro_args(args)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    return check_files(args.files, lambda path: load_robot(path, xargs))
