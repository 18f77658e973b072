"""The pre-scan: one regex pass over comments, strings and braces, before the parser runs.

It keeps the stack of open blocks (keyword, id, position) so messages can name
the block that was left open or closed early; it rejects unterminated comments
and strings and nesting deeper than `MAX_DEPTH`. Linear, not recursive.
"""

from __future__ import annotations

import re

from .errors import SourceText
from .units import MAX_DEPTH

_SCAN = re.compile(r'//[^\n]*|/\*[\s\S]*?\*/|/\*|"(?:[^"\\\n]|\\.)*"|"|[{}]')
_WORD = re.compile(r'[^\s{}()"]+')

#: Blocks whose label is "<keyword> <id or name>" (the others are labelled by their keyword).
NAMED_BLOCKS = ("link", "frame", "robot", "sensor", "obstacle")


class Scan:
    """Brace events and the first structural problem of a file."""

    def __init__(self, t: SourceText):
        self.t = t
        self.events: list[tuple[int, str, str, int]] = []  # (pos, '{'|'}', label, open_pos)
        self.problem: tuple[int, str] | None = None
        self._run()

    def _label(self, start: int, pos: int) -> str:
        words = _WORD.findall(self.t.text, max(start, pos - 200), pos)[-2:]
        if len(words) == 2 and words[0] in NAMED_BLOCKS:
            return f"{words[0]} {words[1]}"
        return words[-1] if words else "block"

    def _run(self) -> None:
        text, t = self.t.text, self.t
        stack: list[tuple[str, int]] = []
        last_closed: tuple[str, int, int] | None = None
        prev_end = 0
        for m in _SCAN.finditer(text):
            s = m.group()
            pos = m.start()
            if s == "{":
                label = self._label(prev_end, pos)
                stack.append((label, pos))
                self.events.append((pos, "{", label, pos))
                if len(stack) > MAX_DEPTH:
                    self.problem = (pos, f"blocks nested deeper than {MAX_DEPTH} levels (a RAFF file "
                                         f"needs at most 4: robot > link > collision > capsule)")
                    return
            elif s == "}":
                if not stack:
                    msg = "unmatched '}': no block is open here"
                    if last_closed is not None:
                        label, opos, cpos = last_closed
                        msg += (f" (the last block, {label} opened at line {t.where(opos)[0]}, "
                                f"was closed at line {t.where(cpos)[0]}; is a '}}' there or earlier too many?)")
                    self.problem = (pos, msg)
                    return
                label, opos = stack.pop()
                last_closed = (label, opos, pos)
                self.events.append((pos, "}", label, opos))
            elif s == "/*":
                self.problem = (pos, "unterminated comment: '/*' without a closing '*/'")
                return
            elif s == '"':
                self.problem = (pos, "unterminated string: '\"' without a closing '\"' on the same line")
                return
            prev_end = m.end()
        if stack:
            parts = [f"{label} (opened at line {t.where(opos)[0]})" for label, opos in reversed(stack)]
            self.problem = (len(text), "end of file inside an unclosed block: missing '}' for "
                            + " and ".join(parts))

    def context(self, pos: int) -> tuple[list[tuple[str, int]], tuple[str, int, int] | None]:
        """Open blocks at `pos` (outermost first) and the last block closed before it."""
        stack: list[tuple[str, int]] = []
        last = None
        for epos, kind, label, opos in self.events:
            if epos >= pos:
                break
            if kind == "{":
                stack.append((label, opos))
            elif stack:
                stack.pop()
                last = (label, opos, epos)
        return stack, last


def describe(stack: list[tuple[str, int]]) -> str:
    """Where an offset is, for messages: "at top level", "in parameters of link 2 (in robot r1)"."""
    if not stack:
        return "at top level"
    names = [label for label, _ in reversed(stack)]
    return "in " + " of ".join(names[:2]) + (f" (in {names[-1]})" if len(names) > 2 else "")


def block_kind(label: str) -> str:
    """The keyword of a block label ("link 2" -> "link")."""
    return label.split()[0] if label else "top level"
