"""RAFF text -> `cinegen_app.model.Document`: the public entry points and the pipeline.

Pipeline (all linear in the size of the file, none of it recursive):

1. `prescan.Scan`: one regex pass over comments, strings and braces (the stack
   of open blocks for messages; unterminated comments/strings; depth limit).
2. lark (LALR, `raff.lark`, built once in `grammar.py`) with the regex lexer of
   `lexer.py`; its transformer turns the parse into the named records of
   `grammar.py`. Failures become messages in `diagnostics.py`.
3. `builder.Builder`: units (mm/deg -> m/rad), bounds and every semantic check,
   each raising `RaffError` at the token that is wrong.

When the pre-scan and the parser both find a problem, the one earlier in the
file is reported: it is the first thing a reader has to fix.

Public: `parse_raff(text, source="<string>", base_dir=None)`, `load_raff(path)`.
"""

from __future__ import annotations

import gc
import os
from pathlib import Path

from ..model import Document
from .builder import Builder
from .diagnostics import BLOCK_KEYWORDS, describe, lex_error, syntax_error
from .errors import RaffError, SourceText
from .grammar import lark_parser
from .lexer import KEYWORDS, LexError
from .prescan import Scan
from .units import DEG, MAX_ANGLE_DEG, MAX_DEPTH, MAX_INT, MAX_LENGTH_MM, MAX_NUMBER_CHARS, to_si

__all__ = ["parse_raff", "load_raff", "MAX_DEPTH", "MAX_LENGTH_MM", "MAX_ANGLE_DEG", "to_si",
           "MAX_NUMBER_CHARS", "MAX_INT", "KEYWORDS", "BLOCK_KEYWORDS", "DEG"]


def parse_raff(text: str, source: str = "<string>", base_dir: str | os.PathLike | None = None) -> Document:
    """Parse RAFF text into a Document (SI units).

    base_dir: the folder relative `path`s, `urdf`s and graphics files are resolved
    against (load_raff passes the file's folder; default: the current directory).
    Raises RaffError (and nothing else) for any problem; missing graphics files
    only add to `Document.warnings`.
    """
    if not isinstance(text, str):
        raise TypeError("parse_raff wants text (str); use load_raff for files")
    text = text.replace("\r\n", "\n").replace("\r", "\n")
    # the parse allocates millions of small objects and no cycles: the cyclic GC
    # would rescan them again and again (big files got ~3x slower), so pause it
    was_enabled = gc.isenabled()
    gc.disable()
    try:
        return _parse(text, str(source), base_dir)
    finally:
        if was_enabled:
            gc.enable()


def _parse(text: str, source: str, base_dir) -> Document:
    t = SourceText(text, source)
    scan = Scan(t)
    from lark.exceptions import UnexpectedInput

    lark_error: RaffError | None = None
    lark_pos = None
    is_eof = False
    tree = None
    try:
        tree = lark_parser().parse(text)
    except LexError as e:
        lark_pos, lark_error = e.pos, lex_error(t, scan, e.pos)
    except UnexpectedInput as e:
        tok = getattr(e, "token", None)
        if tok is None:  # UnexpectedEOF / UnexpectedCharacters (not produced by our lexer)
            pos = getattr(e, "pos_in_stream", None) or len(text)
            lark_pos, lark_error = pos, t.error(pos, f"syntax error {describe(scan.context(pos)[0])}")
        else:
            is_eof = tok.type == "$END"
            lark_error = syntax_error(t, scan, e)
            lark_pos = len(text) if is_eof else tok.start_pos
    if scan.problem is not None:
        ppos, pmsg = scan.problem
        if lark_error is None or is_eof or ppos <= lark_pos:
            raise t.error(ppos, pmsg)
    if lark_error is not None:
        raise lark_error
    base = Path(base_dir) if base_dir is not None else Path.cwd()
    return Builder(t, base).document(tree)


def load_raff(path: str | os.PathLike) -> Document:
    """Read and parse a RAFF file (UTF-8); relative paths resolve against its folder."""
    p = Path(path)
    source = str(path)
    try:
        data = p.read_bytes()
    except OSError as e:
        raise RaffError(f"cannot read file: {e.strerror or e}", source, 0, 0) from None
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as e:
        before = data[:e.start]
        line = before.count(b"\n") + 1
        # the bytes before the bad one on its line are valid UTF-8: count characters, not bytes
        col = len(before[before.rfind(b"\n") + 1:].decode("utf-8")) + 1
        raise RaffError(f"not UTF-8 text: byte 0x{data[e.start]:02x} at byte offset {e.start} "
                        f"(line {line}) cannot be decoded", source, line, col) from None
    if text.startswith("\ufeff"):
        text = text[1:]
    return parse_raff(text, source=source, base_dir=p.absolute().parent)
