"""The robot model: what a RAFF file describes, in SI units (m, rad).

The parser (`cinegen_app.raff.parser`) builds these objects, the writer
(`cinegen_app.raff.writer`) turns them back into text, and the kinematics
(`cinegen_app.kinematics`) compiles a `Robot` into forward kinematics and
Jacobians. Nothing here imports viser, the solver or the sensors.

Node ids: one id space per robot; 0 is the base, links and frames use the
positive ids the file gives them.

Link transform (Khalil–Kleinfinger), for node j with antecedent i = pred(j):

    i_T_j = Rz(gamma) · Tz(epsilon) · Rx(alpha) · Tx(d) · Rz(theta) · Tz(r)

A revolute joint varies theta, a prismatic joint varies r, a fixed one neither;
the values stored here are the home (initial) configuration.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

JOINT_KINDS = ("revolute", "prismatic", "fixed")
LOOP_KINDS = ("rigid", "revolute", "spherical")
SENSOR_DEVICES = ("spaceball", "magellan", "gizmo")

#: Metres per mesh-file unit when a file says nothing (meshes are in mm).
DEFAULT_MESH_SCALE = 0.001

VISUAL_KINDS = ("mesh", "box", "cylinder", "sphere")
COLLISION_KINDS = ("capsule", "sphere")
OBSTACLE_KINDS = ("box", "sphere", "capsule")


@dataclass
class Visual:
    """One drawn shape of a node with its own placement (URDF `<visual>`): a mesh file or a
    primitive. `xyz` (m) and `rpy` (rad, fixed-axis x-y-z) place it in the node's frame."""

    kind: str = "mesh"  # one of VISUAL_KINDS
    filename: Path | None = None  # mesh file (kind "mesh")
    size: tuple[float, ...] = ()  # box (sx, sy, sz) m; cylinder (radius, length) m; sphere (radius,)
    xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)
    scale: tuple[float, float, float] = (1.0, 1.0, 1.0)  # metres per mesh-file unit, per axis
    color: tuple[int, int, int] | None = None  # RGB, 0-255
    opacity: float = 1.0


@dataclass
class CollisionShape:
    """A capsule (segment p1-p2 swept by `radius`) or a sphere (centre p1), in the node's frame, m."""

    kind: str = "sphere"  # one of COLLISION_KINDS
    p1: tuple[float, float, float] = (0.0, 0.0, 0.0)
    p2: tuple[float, float, float] = (0.0, 0.0, 0.0)
    radius: float = 0.0
    line: int = field(default=0, compare=False, repr=False)


@dataclass
class Obstacle:
    """A fixed body of the environment, placed in the robot's base frame (SI).

    box: size = (sx, sy, sz); sphere: size = (radius,); capsule: size = (length, radius),
    its axis along the obstacle's z."""

    id: int
    kind: str = "box"  # one of OBSTACLE_KINDS
    size: tuple[float, ...] = ()
    xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)
    line: int = field(default=0, compare=False, repr=False)


@dataclass
class Mimic:
    """joint = multiplier * joint(master) + offset (offset in SI: rad or m)."""

    master: int
    multiplier: float = 1.0
    offset: float = 0.0
    line: int = field(default=0, compare=False, repr=False)


@dataclass
class Base:
    """The fixed root of a robot (node 0)."""

    filenames: list[Path] = field(default_factory=list)
    color: tuple[int, int, int] | None = None  # RGB, 0-255
    mesh_scale: float = DEFAULT_MESH_SCALE  # metres per mesh-file unit
    name: str | None = None  # e.g. the URDF root link's name
    visuals: list[Visual] = field(default_factory=list)
    draw_generated: bool = True  # False: no generated geometry (a URDF link without <visual>)
    collision: list[CollisionShape] = field(default_factory=list)


@dataclass
class Link:
    """A body moved by one joint relative to its antecedent `pred`."""

    id: int
    pred: int
    joint: str = "revolute"  # one of JOINT_KINDS
    gamma: float = 0.0  # rad, about the antecedent's z
    epsilon: float = 0.0  # m, along the antecedent's z
    alpha: float = 0.0  # rad, about the new x
    d: float = 0.0  # m, along the new x
    theta: float = 0.0  # rad, about the new z (variable if revolute); home value
    r: float = 0.0  # m, along the new z (variable if prismatic); home value
    limits: tuple[float, float] | None = None  # SI (rad or m); None = unlimited
    actuated: bool = False  # a motor joint (the GUI offers a slider that locks it)
    filenames: list[Path] = field(default_factory=list)  # resolved graphics files
    color: tuple[int, int, int] | None = None  # RGB, 0-255
    mesh_scale: float = DEFAULT_MESH_SCALE  # metres per mesh-file unit
    name: str | None = None  # joint name (the URDF joint's); None -> "joint<id>"
    node_name: str | None = None  # the body's name (the URDF child link's)
    velocity: float | None = None  # joint speed limit, rad/s or m/s; None -> a default
    acceleration: float | None = None  # joint acceleration limit, rad/s^2 or m/s^2
    mimic: Mimic | None = None  # this joint follows another one (not a free variable)
    visuals: list[Visual] = field(default_factory=list)
    draw_generated: bool = True  # False: no generated geometry (a URDF link without <visual>)
    collision: list[CollisionShape] = field(default_factory=list)
    line: int = field(default=0, compare=False, repr=False)  # where the file defines it

    @property
    def joint_name(self) -> str:
        """The name the robot link (command stream, recordings, URDF) uses for this joint."""
        return self.name if self.name else f"joint{self.id}"

    @property
    def movable(self) -> bool:
        return self.joint != "fixed"


@dataclass
class Frame:
    """A fixed coordinate frame attached to a base, link or frame (end-effector, tool, mesh holder)."""

    id: int
    pred: int
    gamma: float = 0.0
    epsilon: float = 0.0
    alpha: float = 0.0
    d: float = 0.0
    theta: float = 0.0
    r: float = 0.0
    filenames: list[Path] = field(default_factory=list)
    color: tuple[int, int, int] | None = None
    mesh_scale: float = DEFAULT_MESH_SCALE
    name: str | None = None  # the node's name (a URDF link name)
    visuals: list[Visual] = field(default_factory=list)
    draw_generated: bool = True  # False: no generated geometry (a URDF link without <visual>)
    collision: list[CollisionShape] = field(default_factory=list)
    line: int = field(default=0, compare=False, repr=False)

    joint = "fixed"
    actuated = False
    limits = None
    movable = False


@dataclass
class LoopConstraint:
    """A cut of a closed loop: nodes `a` and `b` must coincide again.

    rigid: the two frames coincide (6 equations); revolute: origins coincide and
    z axes align (5); spherical: origins coincide (3).
    """

    a: int
    b: int
    kind: str = "rigid"  # one of LOOP_KINDS
    line: int = field(default=0, compare=False, repr=False)


@dataclass
class SensorConstraint:
    """Node `node` may follow any of `sensors`; 0 in the tuple means "free" is allowed."""

    node: int
    sensors: tuple[int, ...] = (0,)
    line: int = field(default=0, compare=False, repr=False)


@dataclass
class SensorSpec:
    """A top-level `sensor N { ... }` declaration."""

    id: int
    port: str | None = None
    translation: int = 3  # how many translational dof it drives (0-3)
    rotation: int = 3  # how many rotational dof it drives (0-3)
    device: str = "gizmo"  # one of SENSOR_DEVICES
    baud: int | None = None
    line: int = field(default=0, compare=False, repr=False)


@dataclass
class Robot:
    name: str
    path: Path | None = None  # graphics folder (resolved)
    base: Base = field(default_factory=Base)
    links: dict[int, Link] = field(default_factory=dict)
    frames: dict[int, Frame] = field(default_factory=dict)
    loops: list[LoopConstraint] = field(default_factory=list)
    sensor_constraints: list[SensorConstraint] = field(default_factory=list)
    obstacles: list[Obstacle] = field(default_factory=list)
    #: Self-collision pairs the file allows (never checked), on top of the automatic ones.
    allowed_collisions: list[tuple[int, int]] = field(default_factory=list)
    urdf: Path | None = None  # the URDF the tree was taken from (RAFF `urdf "..."` or import)
    line: int = field(default=0, compare=False, repr=False)

    def node(self, node_id: int) -> Link | Frame | Base:
        if node_id == 0:
            return self.base
        if node_id in self.links:
            return self.links[node_id]
        return self.frames[node_id]

    def name_of(self, node_id: int) -> str | None:
        """The name a node is shown by: its body's (`Base.name`, `Link.node_name`, `Frame.name`:
        the URDF link's), else a link's joint name; None when it has neither (show its id)."""
        node = self.node(node_id)
        return getattr(node, "node_name", None) or node.name or None

    def pred_of(self, node_id: int) -> int | None:
        """The antecedent of a node, None for the base."""
        if node_id == 0:
            return None
        return self.node(node_id).pred  # type: ignore[union-attr]

    def children(self, node_id: int) -> list[int]:
        nodes = list(self.links.values()) + list(self.frames.values())
        return sorted(n.id for n in nodes if n.pred == node_id)


@dataclass
class Document:
    """A whole RAFF file: its robots (in file order) and its sensor declarations."""

    name: str
    robots: dict[str, Robot] = field(default_factory=dict)
    sensors: dict[int, SensorSpec] = field(default_factory=dict)
    obstacles: list[Obstacle] = field(default_factory=list)  # top-level: shared by every robot
    source: str = field(default="<string>", compare=False)
    warnings: list[str] = field(default_factory=list, compare=False)
