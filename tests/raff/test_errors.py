"""Every RAFF error: RaffError at the right line/column with a clear message.

Truth: the rules in docs/raff.md; line/column are
counted by hand from the literal texts below (1-based, as editors show them).
"""

from pathlib import Path

import pytest

from cinegen_app import RaffError, load_raff, parse_raff

DATA = Path(__file__).parent / "data"
H = "RAFF t\n"  # line 1


def err(text: str) -> RaffError:
    with pytest.raises(RaffError) as e:
        parse_raff(text)
    return e.value


CASES = [
    # --- syntax
    ("typo did-you-mean", H + "robot a {\n  link 1 { parameters { alphah 9 } pred 0 }\n}",
     3, 25, "unknown keyword 'alphah' in parameters of link 1", "did you mean 'alpha'?"),
    ("typo in robot block", H + "robot a {\n  lnk 1 { }\n}", 3, 3, "unknown keyword 'lnk'", "did you mean 'link'?"),
    ("unknown word, no guess", H + "robot a {\n  zzzqqq\n}", 3, 3, "unknown keyword 'zzzqqq' in robot a",
     "expected '}', allow_collision, base, constraint, frame, link, obstacle, path, urdf"),
    ("keyword in wrong block", H + "robot a {\n  link 1 { pred 0 }\n  pred 2\n}", 4, 3,
     "'pred' is not allowed in robot a", "closed too early by the '}' at line 3"),
    ("unclosed block at eof", H + "robot a {\n  link 1 { pred 0 \n", 4, 1,
     "missing '}' for link 1 (opened at line 3) and robot a (opened at line 2)", ""),
    ("extra closing brace", H + "robot a {\n}\n}\n", 4, 1, "unmatched '}'",
     "robot a opened at line 2, was closed at line 3"),
    ("unterminated comment", H + "robot a { /* never\n closed }", 2, 11, "unterminated comment", ""),
    ("unterminated string", H + 'robot a { path "abc\n }', 2, 16, "unterminated string", ""),
    ("missing number", H + "robot a {\n  link 1 { parameters { theta } }\n}", 3, 31,
     "missing number after 'theta'", "found '}'"),
    ("limits with one number", H + "robot a { link 1 { pred 0 limits { 5 } } }", 2, 38, "missing number after '5'",
     "limits needs two numbers"),
    ("pred without number", H + "robot a { link 1 { pred } }", 2, 25, "missing number after 'pred'", ""),
    ("nan", H + "robot a { link 1 { parameters { d nan } } }", 2, 35, "'nan' is not a finite number", ""),
    ("minus inf", H + "robot a { link 1 { parameters { d -inf } } }", 2, 35, "'-inf' is not a finite number", ""),
    ("1e400", H + "robot a { link 1 { parameters { d 1e400 } } }", 2, 35, "out of range", ""),
    ("absurd length", H + "robot a { link 1 { parameters { d 2e6 } } }", 2, 35, "2e6 mm is absurd", "1e+06 mm"),
    ("absurd angle", H + "robot a { link 1 { parameters { theta 1e6 } } }", 2, 39, "1e6 degrees is absurd", ""),
    ("too many digits", H + "robot a { link 1 { parameters { d " + "1" * 70 + " } } }", 2, 35, "too many digits", ""),
    ("bad character", H + "robot a { link 1 { @ } }", 2, 20, "unexpected character '@'", "in link 1"),
    ("missing header", "robot a { }", 1, 1, "a RAFF file starts with the header 'RAFF <name>'", ""),
    ("deep nesting", H + "robot a { link 1 { parameters { { { } } } } }", 2, 33, "unexpected '{' in parameters", ""),
    # --- values
    ("link id zero", H + "robot a { link 0 { } }", 2, 16, "link id must be a positive integer", ""),
    ("link id float", H + "robot a { link 1.5 { } }", 2, 16, "link id must be a positive integer", "'1.5'"),
    ("negative frame id", H + "robot a { frame -2 { } }", 2, 17, "frame id must be a positive integer", ""),
    ("unknown joint type", H + "robot a { link 1 { pred 0 type revolut } }", 2, 32, "unknown joint type 'revolut'",
     "did you mean 'revolute'?"),
    ("joint type 3", H + "robot a { link 1 { pred 0 type 3 } }", 2, 32, "unknown joint type '3'", ""),
    ("duplicate field", H + "robot a { link 1 { pred 0 pred 0 } }", 2, 27, "duplicate 'pred' in link 1", ""),
    ("duplicate parameter", H + "robot a { link 1 { pred 0 parameters { d 1 d 2 } } }", 2, 44,
     "duplicate parameter 'd' in link 1", ""),
    ("bad color string", H + 'robot a { base { color "red" } }', 2, 24, "color must be", ""),
    ("color out of range", H + "robot a { base { color { 1 2 300 } } }", 2, 30, "between 0 and 255", ""),
    ("zero scale", H + "robot a { base { scale 0 } }", 2, 24, "scale must be > 0", ""),
    ("fixed joint limits", H + "robot a { link 1 { pred 0 type 0 limits { 1 2 } } }", 2, 34,
     "fixed joint and cannot have limits", ""),
    ("NUL in a path", H + 'robot a { path "~\x00x" }', 2, 16, "cannot contain a NUL character", ""),
    ("NUL in a file name", H + 'robot a { base { filename { "a" "\x00" } } }', 2, 33, "NUL character", ""),
    # --- semantics
    ("duplicate link id", H + "robot a {\n link 3 { pred 0 }\n frame 3 { pred 0 }\n}", 4, 8,
     "duplicate id 3: link 3 is already defined at line 3", ""),
    ("duplicate robot", H + "robot a { }\nrobot a { }", 3, 7, "duplicate robot name 'a'", ""),
    ("duplicate sensor", H + "sensor 1 { }\nsensor 1 { }", 3, 8, "duplicate sensor 1", ""),
    ("pred undefined", H + "robot a {\n link 1 { pred 4 }\n}", 3, 16, "pred of link 1 is 4, which is not defined", ""),
    ("pred cycle", H + "robot a {\n link 1 { pred 0 }\n link 2 { pred 3 }\n link 3 { pred 2 }\n}", 4, 16,
     "pred cycle in robot a: 2 -> 3 -> 2", "not connected to the base"),
    ("self pred", H + "robot a { link 1 { pred 1 } }", 2, 25, "pred cycle in robot a: 1 -> 1", ""),
    ("no pred", H + "robot a {\n link 1 { type 2 }\n}", 3, 7, "link 1 has no pred: it is not connected to the base", ""),
    ("limits reversed", H + "robot a { link 1 { pred 0 limits { 10 -10 } } }", 2, 36,
     "lower limit 10 is above upper limit -10", ""),
    ("home outside limits", H + "robot a {\n link 1 { pred 0\n  parameters { theta 100 }\n  limits { -85 80 } }\n}",
     4, 22, "home value theta = 100 deg is outside its limits [-85, 80] deg", ""),
    ("omitted home outside limits", H + "robot a { link 1 { pred 0 type 1 limits { 10 20 } } }", 2, 34,
     "home value r = 0 (omitted) mm is outside its limits [10, 20] mm", ""),
    ("loop to itself", H + "robot a {\n link 1 { pred 0 }\n constraint { link 1 link 1 }\n}", 4, 2,
     "loop constraint between node 1 and itself", ""),
    ("loop with ancestor over fixed", H + "robot a {\n link 1 { pred 0 }\n link 2 { pred 1 type 0 }\n"
     " frame 3 { pred 2 }\n constraint { link 1 frame 3 }\n}", 6, 2,
     "no loop: 1 is an ancestor of 3 with no movable joint between", ""),
    ("loop without movable joint", H + "robot a {\n link 1 { pred 0 type 0 }\n link 2 { pred 0 type fixed }\n"
     " constraint { link 1 link 2 kind spherical }\n}", 5, 2, "the path between 1 and 2 has no movable joint", ""),
    ("loop undefined one", H + "robot a {\n link 1 { pred 0 }\n constraint { link 1 link 9 }\n}", 4, 2,
     "loop constraint: link 9 is not defined in robot a", ""),
    ("loop three nodes", H + "robot a {\n link 1 { pred 0 }\n constraint { link 1 link 0 link 1 }\n}", 4, 2,
     "exactly two links or frames, this one names 3", ""),
    ("unknown loop kind", H + "robot a {\n link 1 { pred 0 }\n link 2 { pred 0 }\n"
     " constraint { link 1 link 2 kind sphercal }\n}", 5, 34, "unknown loop kind 'sphercal'",
     "did you mean 'spherical'?"),
    ("kind on sensor constraint", H + "robot a { link 1 { pred 0 } constraint { link 1 kind rigid sensor ( 0 ) } }",
     2, 49, "'kind' applies to loop constraints", ""),
    ("undeclared sensor", H + "robot a {\n link 5 { pred 0 }\n constraint { link 5 sensor ( 0 2 ) }\n}", 4, 33,
     "sensor 2 is not declared", ""),
    ("sensor constraint undefined node", H + "robot a { constraint { link 5 sensor ( 0 ) } }", 2, 29,
     "sensor constraint: link 5 is not defined", ""),
    ("empty sensor list", H + "robot a { link 1 { pred 0 } constraint { link 1 sensor ( ) } }", 2, 49,
     "empty sensor list", ""),
    ("sensor dof too big", H + "sensor 1 { translation 4 }", 2, 24, "translation dof count must be between 0 and 3",
     ""),
    ("sensor no dof", H + "sensor 1 { translation 0 rotation 0 }", 2, 8, "sensor 1 drives no degree of freedom", ""),
    ("unknown device", H + "sensor 1 { device spaceballs }", 2, 19, "unknown sensor device 'spaceballs'",
     "did you mean 'spaceball'?"),
    ("bad baud", H + "sensor 1 { baud -5 }", 2, 17, "baud must be between 1 and 10000000", ""),
    # --- extensions: names, speed limits, mimic, collision shapes, obstacles, allowed pairs, urdf
    ('empty name', H + 'robot a { base { name "" } }', 2, 23,
     'name of base must not be empty', ''),
    ('duplicate node name', H + 'robot a { base { name "x" }\n frame 1 { pred 0 name "x" } }', 3, 24,
     "duplicate node name 'x' in robot a: node 0 already has it", ''),
    ('duplicate joint name', H + 'robot a { link 1 { pred 0 name "j" }\n link 2 { pred 1 name "j" } }', 3, 23,
     "duplicate joint name 'j' in robot a: node 1 already has it", ''),
    ('unknown node name', H + 'robot a { link 1 { pred 0 body "upper_arm" }\n constraint { link "uper_arm" sensor ( 0 ) } }', 3, 20,
     "unknown node name 'uper_arm' in robot a", "did you mean 'upper_arm'?"),
    ('name where none', H + 'robot a { link 1 { pred 0 }\n allow_collision "a" 1 }', 3, 18,
     "unknown node name 'a' in robot a", 'no node has a name'),
    ('velocity zero', H + 'robot a { link 1 { pred 0 velocity 0 } }', 2, 36,
     'link 1 velocity must be > 0 deg/s', ''),
    ('acceleration negative', H + 'robot a { link 1 { pred 0 type 1 acceleration -5 } }', 2, 47,
     'link 1 acceleration must be > 0 mm/s^2', ''),
    ('velocity on fixed', H + 'robot a { link 1 { pred 0 type 0 velocity 10 } }', 2, 34,
     'link 1 is a fixed joint and cannot have a velocity limit', ''),
    ('absurd velocity', H + 'robot a { link 1 { pred 0 velocity 1e7 } }', 2, 36,
     '1e7 degrees is absurd', ''),
    ('mimic without master', H + 'robot a { link 1 { pred 0 mimic { multiplier 2 } } }', 2, 27,
     'the mimic of link 1 names no master joint', ''),
    ('mimic of itself', H + 'robot a { link 1 { pred 0 mimic { link 1 } } }', 2, 40,
     'link 1 cannot mimic itself', ''),
    ('mimic undefined', H + 'robot a { link 1 { pred 0 } link 2 { pred 1 } link 3 { pred 2 mimic { link 9 } } }', 2, 76,
     'the mimic of link 3: link 9 is not defined in robot a', ''),
    ('mimic of a frame', H + 'robot a { link 1 { pred 0 } link 2 { pred 1 } frame 5 { pred 2 }\n link 3 { pred 2 mimic { link 5 } } }', 3, 31,
     'the mimic of link 3 names frame 5', 'a mimic follows a movable link'),
    ('mimic of the base', H + 'robot a { link 1 { pred 0 } link 2 { pred 1 } link 3 { pred 2 mimic { link 0 } } }', 2, 76,
     'the mimic of link 3 names the base', ''),
    ('mimic of fixed', H + 'robot a { link 1 { pred 0 type 0 }\n link 2 { pred 1 mimic { link 1 } } }', 3, 31,
     'names link 1, which is fixed', ''),
    ('mimic other type', H + 'robot a { link 1 { pred 0 type 1 }\n link 2 { pred 1 mimic { link 1 } } }', 3, 31,
     'link 2 is revolute and cannot mimic link 1, which is prismatic', ''),
    ('fixed mimic', H + 'robot a { link 1 { pred 0 }\n link 2 { pred 1 type 0 mimic { link 1 } } }', 3, 25,
     'link 2 is fixed and cannot mimic a joint', ''),
    ('actuated mimic', H + 'robot a { link 1 { pred 0 }\n link 2 { pred 1 actuated mimic { link 1 } } }', 3, 27,
     'link 2 is actuated and has a mimic', 'make the master actuated instead'),
    ('mimic loop', H + 'robot a { link 1 { pred 0 mimic { link 2 } }\n link 2 { pred 1 mimic { link 1 } } }', 2, 27,
     'mimic loop in robot a: 1 -> 2 -> 1', ''),
    ('mimic two masters', H + 'robot a { link 1 { pred 0 } link 2 { pred 1 } link 3 { pred 2 mimic { link 1 link 2 } } }', 2, 78,
     'the mimic of link 3 names more than one master joint', ''),
    ('mimic duplicate offset', H + 'robot a { link 1 { pred 0 } link 2 { pred 1 } link 3 { pred 2 mimic { link 1 offset 1 offset 2 } } }', 2, 87,
     "duplicate 'offset' in the mimic of link 3", ''),
    ('mimic link missing value', H + 'robot a { link 1 { pred 0 } link 2 { pred 1 } link 3 { pred 2 mimic { link } } }', 2, 76,
     "missing number after 'link' in mimic of link 3", '(a node id, or a quoted name)'),
    ('capsule count', H + 'robot a { link 1 { pred 0 collision { capsule { 1 2 3 4 5 6 } } } }', 2, 39,
     'capsule of the collision of link 1 takes 7 numbers { X1 Y1 Z1 X2 Y2 Z2 RADIUS }, got 6', ''),
    ('sphere too many', H + 'robot a { base { collision { sphere { 1 2 3 4 5 } } } }', 2, 47,
     'sphere of the collision of base takes 4 numbers { X Y Z RADIUS }, got 5', ''),
    ('zero radius', H + 'robot a { frame 1 { pred 0 collision { sphere { 1 2 3 0 } } } }', 2, 55,
     'frame 1 collision sphere radius must be > 0 mm', ''),
    ('box in collision', H + 'robot a { base { collision { box { 1 2 3 } } } }', 2, 30,
     "'box' is not allowed in collision of base", "expected '}', capsule, sphere"),
    ('obstacle without shape', H + 'obstacle 1 { pose { 0 0 0 0 0 0 } }', 2, 1,
     'obstacle 1 has no shape', ''),
    ('obstacle two shapes', H + 'obstacle 1 { box { 1 2 3 } sphere { 4 } }', 2, 28,
     'obstacle 1 has more than one shape (first: box at line 2)', ''),
    ('obstacle duplicate id', H + 'obstacle 4 { sphere { 1 } }\nrobot a { obstacle 4 { sphere { 2 } } }', 3, 20,
     'duplicate obstacle 4 (first defined at line 2', ''),
    ('obstacle box count', H + 'obstacle 1 { box { 1 2 } }', 2, 14,
     'box of obstacle 1 takes 3 numbers { SX SY SZ }, got 2', ''),
    ('obstacle pose count', H + 'obstacle 1 { sphere { 1 } pose { 1 2 3 4 5 6 7 } }', 2, 46,
     'pose of obstacle 1 takes 6 numbers { X Y Z ROLL PITCH YAW }, got 7', ''),
    ('obstacle negative size', H + 'obstacle 1 { box { 1 -2 3 } }', 2, 22,
     'obstacle 1 size y must be > 0 mm', ''),
    ('obstacle negative length', H + 'obstacle 1 { capsule { -1 2 } }', 2, 24,
     'obstacle 1 length must be >= 0 mm', ''),
    ('obstacle id zero', H + 'obstacle 0 { sphere { 1 } }', 2, 10,
     'obstacle id must be a positive integer', ''),
    ('obstacle absurd pose angle', H + 'obstacle 1 { sphere { 1 } pose { 0 0 0 0 0 2e5 } }', 2, 44,
     'obstacle 1 pose yaw: 2e5 degrees is absurd', ''),
    ('obstacle in link', H + 'robot a { link 1 { pred 0 obstacle 2 { sphere { 1 } } } }', 2, 27,
     "'obstacle' is not allowed in link 1", ''),
    ('allow itself', H + 'robot a { link 1 { pred 0 }\n allow_collision 1 1 }', 3, 2,
     'allow_collision between node 1 and itself', ''),
    ('allow undefined', H + 'robot a { link 1 { pred 0 }\n allow_collision 1 7 }', 3, 20,
     'allow_collision: node 7 is not defined in robot a', ''),
    ('allow twice', H + 'robot a { link 1 { pred 0 }\n allow_collision 0 1\n allow_collision 1 0 }', 4, 2,
     'duplicate allow_collision 1 0 in robot a', ''),
    ('duplicate urdf', H + 'robot a {\n urdf "x.urdf"\n urdf "y.urdf" }', 4, 2,
     "duplicate 'urdf' in robot a (first at line 3)", ''),
    ('urdf with links', H + 'robot a { urdf "x.urdf"\n link 1 { pred 0 } }', 3, 2,
     'robot a takes its tree from the urdf at line 2: it cannot also define base, link or frame blocks', ''),
    ('urdf missing file', H + 'robot a {\n  urdf "/nonexistent-dir/x.urdf" }', 3, 3,
     'urdf file not found: /nonexistent-dir/x.urdf', ''),
    ('name unquoted', H + 'robot a { link 1 { pred 0 name j1 } }', 2, 32,
     "'name' needs a quoted string in link 1 of robot a, found 'j1'", '(write "j1")'),
]


@pytest.mark.parametrize("name,text,line,col,msg,extra", CASES, ids=[c[0] for c in CASES])
def test_error_position_and_message(name, text, line, col, msg, extra):
    e = err(text)
    assert (e.line, e.column) == (line, col), str(e)
    assert msg in e.message, str(e)
    assert extra in e.message, str(e)
    assert e.source == "<string>"
    # str(): source:line:col: message, the offending line, a caret under the column
    shown = str(e).split("\n")
    assert shown[0] == f"<string>:{line}:{col}: {e.message}"
    if line <= len(text.splitlines()):
        head, src, caret = shown
        assert src.strip() == text.split("\n")[line - 1].strip()
        assert caret.index("^") - 4 == col - 1
    else:  # end of file after the last newline: nothing to show
        assert len(shown) == 1


def test_figure5_as_printed_fails_at_the_typo():
    """Figure 5 verbatim (typo `alphah` at line 29, link 2 closed early at line 31, one '}' too many
    at line 60). The right line is the first error a reader meets reading top to bottom, which is
    also the first one lark hits: `alphah` on line 29, with the suggestion `alpha`."""
    with pytest.raises(RaffError) as e:
        load_raff(DATA / "figure5_printed.raff")
    assert (e.value.line, e.value.column) == (29, 7)
    assert "unknown keyword 'alphah' in parameters of link 2" in e.value.message
    assert "did you mean 'alpha'?" in e.value.message


def test_figure5_printed_with_typo_fixed_points_at_the_early_brace():
    """Once `alphah` is fixed, the next error is `type 2` (line 33) outside link 2, and the
    message names the '}' at line 31 that closed link 2 too early."""
    text = (DATA / "figure5_printed.raff").read_text().replace("alphah", "alpha")
    e = err(text)
    assert (e.line, e.column) == (33, 3)
    assert "'type' is not allowed in robot r1" in e.message
    assert "belongs inside link 2: was it closed too early by the '}' at line 31?" in e.message


def test_figure5_with_only_the_braces_balanced_at_the_end_reports_the_typo_first():
    """Removing the surplus final '}' leaves the typo as the first error (file order)."""
    text = (DATA / "figure5_printed.raff").read_text().replace("} // end of robot definition", "")
    assert err(text).line == 29


def test_figure5_fixed_fails_only_on_the_loop_constraint():
    """Balanced and typo-fixed, Figure 5 is still an excerpt: links 5 and 11 do not exist.
    The error is at the `constraint` keyword (line 54); removing that constraint makes it load."""
    with pytest.raises(RaffError) as e:
        load_raff(DATA / "figure5_fixed.raff")
    assert (e.value.line, e.value.column) == (54, 1)
    assert e.value.message == "loop constraint: links 5 and 11 are not defined in robot r1"
    text = (DATA / "figure5_fixed.raff").read_text()
    lines = text.split("\n")
    assert lines[53] == "constraint {"
    ok = "\n".join(lines[:53] + lines[58:])
    assert set(parse_raff(ok).robots["r1"].links) == {1, 2, 6}


def test_non_utf8_bytes_name_the_byte_offset(tmp_path):
    """load_raff on Latin-1 bytes: RaffError naming the offset and line (0xe9 = 'é' in Latin-1)."""
    f = tmp_path / "bad.raff"
    f.write_bytes(b"RAFF t\nrobot a { // caf\xe9\n}\n")
    with pytest.raises(RaffError) as e:
        load_raff(f)
    assert (e.value.line, e.value.column) == (2, 17)
    assert "byte offset 23" in e.value.message and "0xe9" in e.value.message
    assert e.value.source == str(f)


def test_missing_file_is_a_raff_error(tmp_path):
    with pytest.raises(RaffError) as e:
        load_raff(tmp_path / "nope.raff")
    assert "cannot read file" in e.value.message


@pytest.mark.parametrize("text", ["", "   \n\n", "// only a comment\n/* and a block */\n", "\n\t\n"])
def test_empty_or_comment_only_file_says_it_is_empty(text):
    """A file with no tokens at all: the message says the file is empty and points at 1:1
    (the header belongs there), not at "found ''" after the last line."""
    e = err(text)
    assert (e.line, e.column) == (1, 1), str(e)
    assert "the file is empty" in e.message and "'RAFF <name>'" in e.message
    assert "found ''" not in e.message


@pytest.mark.parametrize("refs,expected", [
    ("frame 7 link 1", "loop constraint: frame 7 is not defined in robot a"),
    ("link 1 frame 8", "loop constraint: frame 8 is not defined in robot a"),
    ("frame 7 frame 8", "loop constraint: frames 7 and 8 are not defined in robot a"),
    ("link 7 frame 8", "loop constraint: link 7 and frame 8 are not defined in robot a"),
])
def test_loop_constraint_error_names_frames_as_frames(refs, expected):
    """A constraint may name a link or a frame; the message repeats the user's own
    keyword (`frame 7` is reported as 'frame 7', not 'link 7')."""
    e = err(H + "robot a { link 1 { pred 0 }\n constraint { " + refs + " } }")
    assert (e.line, e.column) == (3, 2)
    assert e.message == expected


def test_non_utf8_column_counts_characters_not_bytes(tmp_path):
    """Column of a bad byte after multi-byte characters on the same line: 'é' and '°' are one
    column each (2 bytes in UTF-8). By hand: `robot a { // é° ` is 16 characters, so the bad
    byte is at column 17."""
    f = tmp_path / "bad.raff"
    f.write_bytes("RAFF t\nrobot a { // é° ".encode() + b"\xff\n}\n")
    with pytest.raises(RaffError) as e:
        load_raff(f)
    assert (e.value.line, e.value.column) == (2, 17)
