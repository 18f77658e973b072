"""Syntax errors: a lark or lexer failure turned into a RaffError a person can act on."""

from __future__ import annotations

import difflib
import re

from .errors import RaffError, SourceText
from .grammar import lexer
from .lexer import KEYWORDS, LexError
from .prescan import Scan, block_kind, describe

#: Which keywords each kind of block accepts (for hints about misplaced keywords).
BLOCK_KEYWORDS = {
    "top level": ("robot", "sensor", "obstacle"),
    "robot": ("path", "base", "link", "frame", "constraint", "obstacle", "allow_collision", "urdf"),
    "base": ("filename", "color", "scale", "name", "collision"),
    "link": ("parameters", "type", "pred", "limits", "filename", "actuated", "color", "scale", "name",
             "body", "velocity", "acceleration", "mimic", "collision"),
    "frame": ("parameters", "pred", "filename", "color", "scale", "name", "collision"),
    "parameters": ("theta", "r", "d", "alpha", "gamma", "epsilon"),
    "constraint": ("link", "frame", "kind", "sensor"),
    "sensor": ("port", "translation", "rotation", "device", "baud"),
    "mimic": ("link", "multiplier", "offset"),
    "collision": ("capsule", "sphere"),
    "obstacle": ("box", "sphere", "capsule", "pose"),
}

NONFINITE = {"nan", "inf", "infinity"}

_DISPLAY = {"RBRACE": "'}'", "LBRACE": "'{'", "LPAR": "'('", "RPAR": "')'", "NUMBER": "a number",
            "STRING": "a quoted string", "NAME": "a name", "$END": "end of file"}


def _show(term: str, keywords: dict[str, str]) -> str:
    inv = {v: k for k, v in keywords.items()}
    if term in inv:
        return inv[term]
    return _DISPLAY.get(term, term)


def did_you_mean(word: str, candidates) -> str | None:
    """The closest candidate to a misspelt word (case-insensitive first), or None."""
    cands = list(candidates)
    low = {c.lower(): c for c in cands}
    if word.lower() in low:
        return low[word.lower()]
    got = difflib.get_close_matches(word, cands, n=1, cutoff=0.6)
    if not got:
        got = difflib.get_close_matches(word.lower(), list(low), n=1, cutoff=0.6)
        got = [low[g] for g in got]
    return got[0] if got else None


def _prev_token(t: SourceText, pos: int):
    prev = None
    try:
        for tok in lexer().tokens(t.text):
            if tok.start_pos >= pos:
                break
            prev = tok
    except LexError:
        pass
    return prev


def syntax_error(t: SourceText, scan: Scan, exc) -> RaffError:
    """Turn a lark UnexpectedToken into a RaffError with a helpful message."""
    tok = exc.token
    keywords = lexer().keywords
    expected = set(exc.expected)
    pos = tok.start_pos if tok.start_pos is not None else len(t.text)
    if tok.type == "$END":
        pos = len(t.text)
    stack, last_closed = scan.context(pos)
    where = describe(stack)
    kind = block_kind(stack[-1][0]) if stack else "top level"
    exp_kw = sorted({_show(e, keywords) for e in expected if e in keywords.values()})
    exp_all = sorted(_show(e, keywords) for e in expected)
    value = str(tok)

    if expected == {"RAFF"}:
        if tok.type == "$END":
            return t.error(0, "the file is empty (nothing but blanks or comments): a RAFF file "
                              "starts with the header 'RAFF <name>'")
        return t.error(pos, f"a RAFF file starts with the header 'RAFF <name>', found '{value}'")
    if tok.type == "$END":
        return t.error(pos, f"unexpected end of file {where}; expected {', '.join(exp_all)}")
    if "NUMBER" in expected and tok.type == "NAME" and value.lower() in NONFINITE:
        return t.error(pos, f"'{value}' is not a finite number")
    if "NUMBER" in expected and tok.type != "NUMBER":
        prev = _prev_token(t, pos)
        after = f" after '{prev}'" if prev is not None else ""
        found = "'}'" if tok.type == "RBRACE" else f"'{value}'"
        hint = ""
        if kind == "limits":
            hint = " (limits needs two numbers: { lower upper })"
        elif kind == "color":
            hint = " (color needs three numbers 0-255: { R G B })"
        elif "STRING" in expected:
            hint = " (a node id, or a quoted name)"
        return t.error(pos, f"missing number{after} {where}: found {found}{hint}")
    if tok.type == "NAME" and expected == {"STRING"}:
        prev = _prev_token(t, pos)
        return t.error(pos, f"'{prev}' needs a quoted string {where}, found '{value}' (write \"{value}\")")
    if tok.type == "NAME":
        guess = did_you_mean(value, exp_kw) or did_you_mean(value, KEYWORDS)
        msg = f"unknown keyword '{value}' {where}"
        if guess is not None:
            msg += f"; did you mean '{guess}'?"
            if guess not in exp_kw:
                msg += f" ('{guess}' is not allowed here either)"
        else:
            msg += f"; expected {', '.join(exp_all)}"
        return t.error(pos, msg)
    if tok.type in keywords.values():
        msg = f"'{value}' is not allowed {where}; expected {', '.join(exp_all)}"
        belongs = [k for k, kws in BLOCK_KEYWORDS.items() if value in kws and k != "top level"]
        if last_closed is not None and block_kind(last_closed[0]) in belongs:
            label, opos, cpos = last_closed
            msg += (f" ('{value}' belongs inside {label}: was it closed too early by the '}}' "
                    f"at line {t.where(cpos)[0]}?)")
        elif belongs and kind not in belongs:
            msg += f" ('{value}' belongs inside a {' or '.join(belongs)} block)"
        return t.error(pos, msg)
    shown = {"RBRACE": "'}'", "LBRACE": "'{'", "LPAR": "'('", "RPAR": "')'"}.get(tok.type, f"'{value}'")
    what = "number " if tok.type == "NUMBER" else ("string " if tok.type == "STRING" else "")
    return t.error(pos, f"unexpected {what}{shown} {where}; expected {', '.join(exp_all)}")


def lex_error(t: SourceText, scan: Scan, pos: int) -> RaffError:
    """No token starts at `pos`: a bad character, or `-nan`/`+inf`."""
    text = t.text
    ch = text[pos]
    stack, _ = scan.context(pos)
    rest = text[pos:pos + 12].lower()
    if ch in "+-" and re.match(r"[+-](nan|inf)", rest):
        word = re.match(r"[+-][a-z]+", rest).group()
        return t.error(pos, f"'{word}' is not a finite number")
    shown = repr(ch) if not ch.isprintable() or ch in " '" else f"'{ch}'"
    return t.error(pos, f"unexpected character {shown} (U+{ord(ch):04X}) {describe(stack)}")

