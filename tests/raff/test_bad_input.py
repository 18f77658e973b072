"""Bad or huge input: nothing but RaffError escapes the parser; big or deep inputs give the right result.

Truth: the parser's contract (any input -> Document or RaffError at a real
position; 10,000-deep nesting does not overflow the stack; a huge file gives
the same model as a small one). Speed is measured in benchmarks/raff_bench.py.
"""

import string
from pathlib import Path

import pytest

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from cinegen_app import Document, RaffError, load_raff, parse_raff
from cinegen_app.raff.errors import SourceText
from cinegen_app.raff.lexer import KEYWORDS
from cinegen_app.raff.prescan import Scan
from cinegen_app.raff.units import MAX_DEPTH

DATA = Path(__file__).parent / "data"
SEEDS = [(DATA / n).read_text() for n in ("figure5_printed.raff", "figure5_fixed.raff", "figure6.raff")]
SEEDS.append("""RAFF t
sensor 1 { port "/dev/ttyS0" device magellan baud 9600 translation 3 rotation 0 }
robot a { base { color "#102030" scale 25.4 }
  link 1 { pred 0 actuated parameters { d 100 alpha 90 } limits { -90 90 } }
  link 2 { pred 1 type 1 parameters { r 50 } limits { 0 100 } color { 1 2 3 } }
  link 3 { pred 0 }
  frame 4 { pred 2 parameters { r 10 } }
  constraint { link 3 frame 4 kind spherical }
  constraint { link 2 sensor ( 0 1 ) }
}""")
SEEDS.append((Path(__file__).parents[2] / "docs" / "raff.md").read_text().split("RAFF Gripper", 1)[1]
             .split("```", 1)[0].join(["RAFF Gripper", ""]))
SEEDS.append("""RAFF u
obstacle 1 { capsule { 0 10 } }
robot b {
  urdf "/nonexistent-dir/t.urdf"
  allow_collision "a" 2
  constraint { link "x" link 0 kind rigid }
}""")


def parses_or_raff_error(text: str) -> None:
    try:
        doc = parse_raff(text, base_dir="/nonexistent-dir")
    except RaffError as e:
        assert e.line >= 0 and e.column >= 0 and isinstance(e.message, str)
        str(e)  # rendering must not fail either
    else:
        assert isinstance(doc, Document)


FUZZ = settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@FUZZ
@given(st.binary(max_size=400))
def test_random_bytes(data):
    parses_or_raff_error(data.decode("utf-8", errors="replace"))
    parses_or_raff_error("RAFF x\n" + data.decode("latin-1"))


TOKENS = list(KEYWORDS) + ["{", "}", "(", ")", "0", "1", "2", "-3", "1.5", "1e400", "nan", "inf", "-inf",
                           "90", "1e6", '"a.stl"', '"#ff0000"', "revolute", "prismatic", "fixed", "rigid",
                           "spherical", "spaceball", "gizmo", "alphah", "// c\n", "/* c */", "/*", '"', "\n",
                           "@", "r1", "99999999999999999999", 'path "~\x00"', '"~nobody/x"', "filename {",
                           '"j1"', '""', '"\x00"', "link 1 {", "pred 0", "mimic {", "collision {", "capsule {",
                           "sphere {", "box {", "pose {", "obstacle 1 {", 'urdf "/nonexistent-dir/x.urdf"',
                           "allow_collision 0 1", 'link "j1"', "0.0", "-1", "1e5", "2e6"]


@FUZZ
@given(st.lists(st.sampled_from(TOKENS), max_size=60))
def test_token_soup(tokens):
    parses_or_raff_error("RAFF t robot r1 { " + " ".join(tokens))
    parses_or_raff_error(" ".join(tokens))


@FUZZ
@given(st.sampled_from(SEEDS), st.lists(st.tuples(st.integers(0, 10**6), st.integers(0, 8),
                                                  st.text(string.printable + "{}", max_size=6)), max_size=5))
def test_mutated_valid_files(seed, edits):
    text = seed
    for pos, cut, ins in edits:
        pos %= len(text) + 1
        text = text[:pos] + ins + text[pos + cut:]
    parses_or_raff_error(text)


@settings(max_examples=50, deadline=None)
@given(st.binary(max_size=200))
def test_load_raff_random_bytes(tmp_path_factory, data):
    f = tmp_path_factory.mktemp("fz") / "f.raff"
    f.write_bytes(data)
    try:
        doc = load_raff(f)
    except RaffError as e:
        assert e.source == str(f) and e.line >= 0 and e.column >= 0 and e.message
    else:
        assert isinstance(doc, Document) and doc.source == str(f)


def test_deep_nesting_is_a_raff_error_not_recursion():
    """10,000 nested braces at top level, inside a robot, and 10,000 closing braces."""
    for text in ("RAFF t " + "{" * 10_000 + "}" * 10_000,
                 "RAFF t robot a { " + "{" * 10_000,
                 "RAFF t robot a { link 1 { parameters { " + "{ " * 10_000,
                 "RAFF t " + "}" * 10_000,
                 "RAFF t " + "robot a { " * 10_000):
        try:
            parse_raff(text)
        except RaffError as e:
            assert e.line == 1
        else:
            raise AssertionError("accepted")


def test_depth_limit_in_the_prescan():
    """The pre-scan stops at the first brace deeper than MAX_DEPTH, naming the limit
    (a guard: it never has to hold a deeper stack than that)."""
    text = "RAFF t " + "{" * (MAX_DEPTH + 5)
    scan = Scan(SourceText(text, "<string>"))
    pos, msg = scan.problem
    assert pos == len("RAFF t ") + MAX_DEPTH  # the (MAX_DEPTH + 1)-th brace
    assert f"nested deeper than {MAX_DEPTH} levels" in msg


def test_too_deep_nesting_reports_the_first_brace_the_grammar_refuses():
    """Braces in strings and comments do not count; the reader is sent to the first
    '{' that cannot be there (at top level after the robot), before the depth limit."""
    head = "RAFF t robot a { /* { */ " + "".join('path "{"' for _ in range(3)) + "} "
    text = head + "{" * (MAX_DEPTH + 5)
    with pytest.raises(RaffError) as e:
        parse_raff(text)
    assert (e.value.line, e.value.column) == (1, len(head) + 1)
    assert e.value.message.startswith("unexpected '{' at top level")


def test_ten_megabyte_file_gives_every_link():
    """10 MB: a robot with long comments and many mesh files (what a big real file looks like)."""
    link = ('  /* ' + "x" * 2000 + ' */\n  link {i} {{ pred {p} parameters {{ d 100 alpha 90 }} '
            'filename {{ ' + '"mesh_part.stl" ' * 40 + '}} }}\n')
    parts, size, i = ["RAFF big\nrobot a {\n"], 0, 1
    while size < 10_000_000:
        s = link.format(i=i, p=i - 1)
        parts.append(s)
        size += len(s)
        i += 1
    parts.append("}\n")
    text = "".join(parts)
    doc = parse_raff(text, base_dir="/nonexistent-dir")
    links = doc.robots["a"].links
    assert len(links) == i - 1
    assert links[i - 1].pred == i - 2 and links[i - 1].d == 0.1
    assert len(links[1].filenames) == 40
    assert len(doc.warnings) == 1  # one warning per distinct missing file


def test_two_megabyte_dense_file_gives_every_robot():
    """~2 MB of dense links (~500k tokens): 215 equal robots of 100 links each."""
    block = "".join(f"link {i} {{ parameters {{ theta 10.5 d 150.0 alpha 90.0 }} type 2 pred {i - 1} "
                    f"limits {{ -85.0 80.0 }} }}\n" for i in range(1, 101))
    text = "RAFF big\n" + "".join(f"robot r{k} {{\n{block}}}\n" for k in range(215))
    assert len(text) > 2_000_000
    doc = parse_raff(text)
    assert len(doc.robots) == 215
    first = parse_raff("RAFF big\nrobot r0 {\n" + block + "}\n").robots["r0"]
    assert all(r.links == first.links for r in doc.robots.values())


@pytest.mark.parametrize("text,col,msg", [
    ("RAFF t " + "@" * 10_000_000, 8, "unexpected character '@'"),
    ("RAFF t robot a { link 1 { pred 0 } " + "x " * 5_000_000, 36, "unknown keyword 'x' in robot a"),
])
def test_ten_megabyte_garbage_fails_at_the_first_bad_token(text, col, msg):
    """An error in a huge one-line file points at its first bad token, and the line shown
    under the message is clipped to a readable width."""
    with pytest.raises(RaffError) as e:
        parse_raff(text)
    assert (e.value.line, e.value.column) == (1, col)
    assert e.value.message.startswith(msg)
    shown = str(e.value).split("\n")
    assert len(shown) == 3 and len(shown[1]) < 260
    assert shown[1][shown[2].index("^")] == text[col - 1]  # the caret is under the bad token
