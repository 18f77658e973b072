"""Reading one value of a RAFF file: numbers with units and bounds, integers, ids, strings, paths."""

from __future__ import annotations

import math
import os
import re
from pathlib import Path

from .errors import RaffError, SourceText
from .units import MAX_ANGLE_DEG, MAX_INT, MAX_LENGTH_MM, MAX_NUMBER_CHARS, to_si

_INT = re.compile(r"[+-]?\d{1,12}")


def unquote(tok) -> str:
    """The text of a NAME or STRING token (quotes and escapes removed)."""
    s = str(tok)
    if tok.type != "STRING":
        return s
    return re.sub(r"\\(.)", lambda m: m.group(1), s[1:-1])


class ValueReader:
    """Token -> checked value, raising a RaffError at the token when it is wrong."""

    def __init__(self, t: SourceText, base_dir: Path):
        self.t = t
        self.base_dir = base_dir
        self.warnings: list[str] = []
        self._exists: dict[Path, bool] = {}

    def err(self, tok, message: str) -> RaffError:
        return self.t.error(tok.start_pos, message)

    def where(self, tok) -> int:
        """The line of a token."""
        return self.t.where(tok.start_pos)[0]

    def number(self, tok, what: str, unit: str | None = None) -> float:
        """A finite number; with unit 'mm' or 'deg', bounded and converted to SI."""
        s = str(tok)
        if len(s) > MAX_NUMBER_CHARS:
            raise self.err(tok, f"{what}: number has too many digits ({len(s)} characters, at most "
                                f"{MAX_NUMBER_CHARS})")
        v = float(s)
        if not math.isfinite(v):
            raise self.err(tok, f"{what}: {s} is out of range (not a finite number)")
        if unit == "mm" and abs(v) > MAX_LENGTH_MM:
            raise self.err(tok, f"{what}: {s} mm is absurd (|length| must be at most {MAX_LENGTH_MM:g} mm)")
        if unit == "deg" and abs(v) > MAX_ANGLE_DEG:
            raise self.err(tok, f"{what}: {s} degrees is absurd (|angle| must be at most {MAX_ANGLE_DEG:g} deg)")
        return to_si(s, unit) if unit else v

    def positive(self, tok, what: str, unit: str, shown_unit: str) -> float:
        """A number > 0 (a radius, a size, a speed limit) in SI."""
        v = self.number(tok, what, unit)
        if not v > 0:
            raise self.err(tok, f"{what} must be > 0 {shown_unit}, got {tok}")
        return v

    def integer(self, tok, what: str, lo: int = 0, hi: int = MAX_INT) -> int:
        s = str(tok)
        if not _INT.fullmatch(s):
            raise self.err(tok, f"{what} must be an integer, got '{s}'")
        v = int(s)
        if not lo <= v <= hi:
            raise self.err(tok, f"{what} must be between {lo} and {hi}, got {v}")
        return v

    def node_id(self, tok, what: str) -> int:
        """A positive id of a link, frame, sensor or obstacle block."""
        s = str(tok)
        if not _INT.fullmatch(s) or int(s) <= 0 or int(s) > MAX_INT:
            raise self.err(tok, f"{what} id must be a positive integer (0 is the base), got '{s}'")
        return int(s)

    def text(self, tok, what: str) -> str:
        """A quoted name: not empty, no NUL."""
        s = unquote(tok)
        if not s:
            raise self.err(tok, f"{what} must not be empty")
        if "\x00" in s:
            raise self.err(tok, f"{what} cannot contain a NUL character")
        return s

    def resolve(self, tok, folder: Path | None) -> Path:
        """A path token, `~` expanded, relative to `folder` (default: the file's folder)."""
        name = unquote(tok)
        if "\x00" in name:
            raise self.err(tok, "a path cannot contain a NUL character")
        try:
            p = Path(os.path.expanduser(name))
        except (ValueError, OSError) as e:  # pragma: no cover - NUL is caught above
            raise self.err(tok, f"bad path {tok}: {e}") from None
        if not p.is_absolute():
            p = (folder if folder is not None else self.base_dir) / p
        return p

    def check_file(self, path: Path, tok) -> None:
        """Warn (once per file) when a graphics file does not exist."""
        if path not in self._exists:
            try:
                self._exists[path] = path.is_file()
            except (OSError, ValueError):
                self._exists[path] = False
            if not self._exists[path]:
                self.warnings.append(f"{self.t.loc(tok.start_pos)}: warning: graphics file not found: {path} "
                                     f"(generated geometry will be drawn instead)")
