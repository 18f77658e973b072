"""The lark parser for raff.lark (built once) and the named records its transformer makes.

Every record keeps the tokens it came from (`kw` is the keyword token), so the
builder can point an error at the exact line and column.
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path
from typing import Any, NamedTuple

from .lexer import lexer_class

GRAMMAR_PATH = Path(__file__).with_name("raff.lark")

Token = Any  # lark.Token (a str with .type and .start_pos)


class Header(NamedTuple):
    kw: Token
    name: Token


class RobotBlock(NamedTuple):
    kw: Token
    name: Token
    items: list


class SensorBlock(NamedTuple):
    kw: Token
    id: Token
    fields: list  # of Setting


class BaseBlock(NamedTuple):
    kw: Token
    fields: list


class NodeBlock(NamedTuple):
    """`link N { ... }` or `frame N { ... }` (`kw` says which)."""

    kw: Token
    id: Token
    fields: list


class Setting(NamedTuple):
    """A keyword and its one value: `pred 3`, `type fixed`, `name "x"`, `multiplier 2`, `theta 90`..."""

    kw: Token
    value: Token


class Flag(NamedTuple):
    """A keyword alone: `actuated`."""

    kw: Token


class Parameters(NamedTuple):
    kw: Token
    params: list  # of Setting


class Limits(NamedTuple):
    kw: Token
    lo: Token
    hi: Token


class Filenames(NamedTuple):
    kw: Token
    files: list  # of STRING tokens


class Color(NamedTuple):
    kw: Token
    values: list  # one STRING or three NUMBERs


class Constraint(NamedTuple):
    kw: Token
    items: list  # of NodeRef, Setting (kind), SensorList


class NodeRef(NamedTuple):
    """`link 3`, `frame 4`, `link "panda_hand"`: `ref` is a NUMBER or a STRING token."""

    kw: Token
    ref: Token


class SensorList(NamedTuple):
    kw: Token
    ids: list


class Mimic(NamedTuple):
    kw: Token
    items: list  # of NodeRef, Setting (multiplier, offset)


class Collision(NamedTuple):
    kw: Token
    shapes: list  # of Shape


class Shape(NamedTuple):
    """`capsule { ... }`, `sphere { ... }`, `box { ... }`, `pose { ... }`: a keyword and its numbers."""

    kw: Token
    numbers: list


class ObstacleBlock(NamedTuple):
    kw: Token
    id: Token
    items: list  # of Shape (the shape and the pose)


class AllowCollision(NamedTuple):
    kw: Token
    a: Token
    b: Token


def _transformer():
    from lark import Transformer

    class ToRecords(Transformer):
        """Every grammar rule becomes one of the records above."""

        def start(self, c):
            return c

        def header(self, c):
            return Header(c[0], c[1])

        def name(self, c):
            return c[0]

        def robot(self, c):
            return RobotBlock(c[0], c[1], c[2:])

        def base(self, c):
            return BaseBlock(c[0], c[1:])

        def link(self, c):
            return NodeBlock(c[0], c[1], c[2:])

        frame = link

        def parameters(self, c):
            return Parameters(c[0], c[1:])

        def limits(self, c):
            return Limits(c[0], c[1], c[2])

        def filename(self, c):
            return Filenames(c[0], c[1:])

        def actuated(self, c):
            return Flag(c[0])

        def color(self, c):
            return Color(c[0], c[1:])

        def constraint(self, c):
            return Constraint(c[0], c[1:])

        def node_ref(self, c):
            return NodeRef(c[0], c[1])

        def sensor_list(self, c):
            return SensorList(c[0], c[1:])

        def sensor_decl(self, c):
            return SensorBlock(c[0], c[1], c[2:])

        def mimic(self, c):
            return Mimic(c[0], c[1:])

        def collision(self, c):
            return Collision(c[0], c[1:])

        def shape(self, c):
            return Shape(c[0], c[1:])

        cshape = pose = shape

        def obstacle(self, c):
            return ObstacleBlock(c[0], c[1], c[2:])

        def allow_collision(self, c):
            return AllowCollision(c[0], c[1], c[2])

        def _setting(self, c):
            return Setting(c[0], c[1])

        path = param = type = pred = scale = kind = sensor_item = _setting
        node_name = body = velocity = acceleration = multiplier = offset = urdf = _setting

    return ToRecords()


@lru_cache(maxsize=1)
def lark_parser():
    """The Lark object, built once per process."""
    from lark import Lark
    return Lark(GRAMMAR_PATH.read_text(encoding="utf-8"), parser="lalr",
                lexer=lexer_class(), transformer=_transformer())


def lexer():
    """The lexer instance of `lark_parser()` (it knows the keyword -> terminal map)."""
    lark_parser()
    return lexer_class().instance
