"""Collision shapes of nodes and obstacles of the environment: RAFF numbers (mm, deg) -> model (SI)."""

from __future__ import annotations

from ..model import CollisionShape, Obstacle
from .grammar import Collision, ObstacleBlock, Shape

#: Numbers each shape takes, and what they are (for messages and docs).
COLLISION_FORMS = {"capsule": ("X1 Y1 Z1 X2 Y2 Z2 RADIUS", 7), "sphere": ("X Y Z RADIUS", 4)}
OBSTACLE_FORMS = {"box": ("SX SY SZ", 3), "sphere": ("RADIUS", 1), "capsule": ("LENGTH RADIUS", 2)}
POSE_FORM = ("X Y Z ROLL PITCH YAW", 6)


class Shapes:
    """Mixin of the builder (needs ValueReader's err/number/positive/node_id/where)."""

    obstacle_lines: dict[int, int]

    def _count(self, shape: Shape, form: tuple[str, int], what: str) -> None:
        names, n = form
        if len(shape.numbers) != n:
            at = shape.numbers[n] if len(shape.numbers) > n else shape.kw
            raise self.err(at, f"{shape.kw} of {what} takes {n} number{'s' if n > 1 else ''} "
                               f"{{ {names} }}, got {len(shape.numbers)}")

    def collision(self, block: Collision, what: str) -> list[CollisionShape]:
        """`collision { capsule { X1 Y1 Z1 X2 Y2 Z2 R } sphere { X Y Z R } ... }` in the node's frame."""
        out = []
        for shape in block.shapes:
            kind = str(shape.kw)
            self._count(shape, COLLISION_FORMS[kind], f"the collision of {what}")
            nums = shape.numbers
            label = f"{what} collision {kind}"
            pts = [self.number(v, label, "mm") for v in nums[:-1]]
            radius = self.positive(nums[-1], f"{label} radius", "mm", "mm")
            p1 = tuple(pts[:3])
            p2 = tuple(pts[3:6]) if kind == "capsule" else p1
            out.append(CollisionShape(kind=kind, p1=p1, p2=p2, radius=radius, line=self.where(shape.kw)))
        return out

    def obstacle(self, block: ObstacleBlock) -> Obstacle:
        """`obstacle N { box { SX SY SZ } | sphere { R } | capsule { L R }  pose { x y z roll pitch yaw } }`."""
        oid = self.node_id(block.id, "obstacle")
        what = f"obstacle {oid}"
        if oid in self.obstacle_lines:
            raise self.err(block.id, f"duplicate obstacle {oid} (first defined at line {self.obstacle_lines[oid]}; "
                                     f"obstacle ids are unique in a file)")
        self.obstacle_lines[oid] = self.where(block.kw)
        obs = Obstacle(id=oid, line=self.where(block.kw))
        shapes = [s for s in block.items if str(s.kw) != "pose"]
        poses = [s for s in block.items if str(s.kw) == "pose"]
        if not shapes:
            raise self.err(block.kw, f"{what} has no shape: give one of box {{ SX SY SZ }}, sphere {{ RADIUS }}, "
                                     f"capsule {{ LENGTH RADIUS }}")
        if len(shapes) > 1:
            raise self.err(shapes[1].kw, f"{what} has more than one shape (first: {shapes[0].kw} at line "
                                         f"{self.where(shapes[0].kw)}); an obstacle is exactly one shape")
        if len(poses) > 1:
            raise self.err(poses[1].kw, f"duplicate 'pose' in {what} (first at line {self.where(poses[0].kw)})")
        shape = shapes[0]
        obs.kind = str(shape.kw)
        self._count(shape, OBSTACLE_FORMS[obs.kind], what)
        labels = {"box": ("size x", "size y", "size z"), "sphere": ("radius",), "capsule": ("length", "radius")}
        size = []
        for tok, label in zip(shape.numbers, labels[obs.kind]):
            if label == "length":  # a capsule of length 0 is a sphere: allowed
                v = self.number(tok, f"{what} {label}", "mm")
                if v < 0:
                    raise self.err(tok, f"{what} {label} must be >= 0 mm, got {tok}")
            else:
                v = self.positive(tok, f"{what} {label}", "mm", "mm")
            size.append(v)
        obs.size = tuple(size)
        if poses:
            self._count(poses[0], POSE_FORM, what)
            nums = poses[0].numbers
            obs.xyz = tuple(self.number(v, f"{what} pose {k}", "mm") for v, k in zip(nums[:3], "xyz"))
            obs.rpy = tuple(self.number(v, f"{what} pose {k}", "deg")
                            for v, k in zip(nums[3:], ("roll", "pitch", "yaw")))
        return obs
