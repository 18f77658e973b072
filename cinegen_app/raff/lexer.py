"""The RAFF lexer: one regex built from the grammar's terminals, keywords re-typed by lookup."""

from __future__ import annotations

import re
from functools import lru_cache

#: The reserved words (the grammar's keyword terminals; tests check the two agree).
KEYWORDS = ("RAFF", "robot", "path", "base", "link", "frame", "parameters", "theta", "r", "d",
            "alpha", "gamma", "epsilon", "type", "pred", "limits", "filename", "actuated", "color",
            "scale", "constraint", "kind", "sensor", "port", "translation", "rotation", "device",
            "baud", "name", "body", "velocity", "acceleration", "mimic", "multiplier", "offset",
            "collision", "capsule", "sphere", "box", "obstacle", "pose", "allow_collision", "urdf")


class LexError(Exception):
    """No terminal matches at offset `pos`."""

    def __init__(self, pos: int):
        super().__init__(pos)
        self.pos = pos


@lru_cache(maxsize=1)
def lexer_class():
    """The lark Lexer subclass (built lazily so importing this module does not import lark)."""
    from lark import Token
    from lark.lexer import Lexer, PatternStr

    class RaffLexer(Lexer):
        """A one-regex lexer built from the grammar's terminals (lark's own is ~5x slower).

        Keywords are matched as NAME and re-typed by a dict lookup, so `alphah`
        is one NAME token (never `alpha` + `h`).
        """

        instance = None

        def __init__(self, lexer_conf):
            type(self).instance = self
            groups = []
            self.keywords: dict[str, str] = {}
            self.ignore = set(lexer_conf.ignore)
            for t in lexer_conf.terminals:
                if isinstance(t.pattern, PatternStr) and re.fullmatch(r"[A-Za-z_]\w*", t.pattern.value):
                    self.keywords[t.pattern.value] = t.name
                else:
                    groups.append(f"(?P<{t.name}>{t.pattern.to_regexp()})")
            self.regex = re.compile("|".join(groups))

        def lex(self, data, parser_state=None):
            text = data if isinstance(data, str) else data.text
            yield from self.tokens(text)

        def tokens(self, text):
            match = self.regex.match
            keywords = self.keywords
            ignore = self.ignore
            new = str.__new__
            pos, n = 0, len(text)
            while pos < n:
                m = match(text, pos)
                if m is None:
                    raise LexError(pos)
                kind = m.lastgroup
                end = m.end()
                if kind not in ignore:
                    value = m.group()
                    if kind == "NAME":
                        kind = keywords.get(value, "NAME")
                    tok = new(Token, value)  # lark's Token.__new__ is slow; fill its slots directly
                    tok.type = kind
                    tok.value = value
                    tok.start_pos = tok.end_pos = pos
                    tok.line = tok.column = tok.end_line = tok.end_column = None
                    yield tok
                pos = end

    return RaffLexer
