"""RaffError: a problem in a robot file (RAFF, URDF, xacro) with its file, line and column, and the text it
points into (`SourceText`). Below every reader: the RAFF parser and the URDF reader both raise it."""

from __future__ import annotations

import bisect
import re


class RaffError(Exception):
    """A RAFF file could not be read.

    `str(err)` reads ``source:line:column: message`` followed by the offending
    line and a caret under the column (when the text is known).
    """

    def __init__(self, message: str, source: str = "<string>", line: int = 0, column: int = 0,
                 text: str | None = None):
        self.message = message
        self.source = source
        self.line = line
        self.column = column
        self.text = text
        super().__init__(self.__str__())

    def __str__(self) -> str:
        head = f"{self.source}:{self.line}:{self.column}: {self.message}"
        if self.text is None or self.line <= 0:
            return head
        lines = self.text.splitlines()
        if self.line > len(lines):
            return head
        src = lines[self.line - 1].expandtabs(1)
        if len(src) > 200:  # keep huge one-line files readable
            start = max(0, self.column - 100)
            src = src[start:start + 200]
            col = self.column - start
        else:
            col = self.column
        return f"{head}\n    {src}\n    {' ' * max(col - 1, 0)}^"


class SourceText:
    """The source text with fast offset -> (line, column) lookup, and errors at an offset."""

    def __init__(self, text: str, source: str):
        self.text = text
        self.source = source
        self._starts: list[int] | None = None

    def where(self, pos: int) -> tuple[int, int]:
        if self._starts is None:
            self._starts = [0] + [m.end() for m in re.finditer("\n", self.text)]
        i = bisect.bisect_right(self._starts, pos) - 1
        return i + 1, pos - self._starts[i] + 1

    def display_text(self) -> str:
        # RaffError splits lines with str.splitlines, which also breaks on these;
        # blank them so its line numbers agree with ours (which count only \n).
        return re.sub("[\x0b\x0c\x1c\x1d\x1e\x85\u2028\u2029]", " ", self.text)

    def error(self, pos: int, message: str) -> RaffError:
        line, col = self.where(pos)
        return RaffError(message, self.source, line, col, self.display_text())

    def loc(self, pos: int) -> str:
        line, col = self.where(pos)
        return f"{self.source}:{line}:{col}"
