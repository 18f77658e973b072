"""RAFF files that must be accepted, and the model they give.

Truths: the paper's Figures 5 and 6 (sec. 3.1.3), the unit definitions
(1 mm = 1e-3 m, 1 deg = pi/180 rad), and docs/raff.md for the extensions.
"""

import math
from pathlib import Path

import pytest

from cinegen_app import RaffError, load_raff, parse_raff
from cinegen_app.raff.grammar import lark_parser as _lark

DATA = Path(__file__).parent / "data"


def test_grammar_object_is_built_once():
    """The Lark object is built once per process (cached): building it is the slow part."""
    assert _lark() is _lark()
    assert _lark().options.parser == "lalr"


def test_figure6_sensor_block_and_sensor_constraint_are_accepted():
    """Figure 6 verbatim: a top-level sensor on a serial port, link 5 may follow sensor 0 or 1."""
    doc = load_raff(DATA / "figure6.raff")
    assert doc.name == "Figure6"
    s = doc.sensors[1]
    assert (s.port, s.translation, s.rotation, s.device, s.baud) == ("/dev/ttyd2", 3, 3, "spaceball", None)
    sc = doc.robots["r1"].sensor_constraints
    assert [(c.node, c.sensors) for c in sc] == [(5, (0, 1))]


def test_figure5_fixed_without_the_loop_gives_the_papers_tree():
    """Figure 5 (braces balanced, typo fixed, loop removed): values converted mm->m, deg->rad."""
    text = (DATA / "figure5_fixed.raff").read_text()
    start = text.index("// define the constraint")
    text = text[:start] + text[text.index("} // end of robot"):]
    doc = parse_raff(text, base_dir=DATA)
    r = doc.robots["r1"]
    assert r.path == Path.home() / "GKG/Models/delta-4"
    assert r.base.filenames == [Path.home() / "GKG/Models/delta-4/platform.dxf"]
    l1, l2, l6 = r.links[1], r.links[2], r.links[6]
    assert (l1.pred, l1.joint, l1.d, l1.alpha) == (0, "revolute", 1.5, math.pi / 2)
    assert l1.limits == pytest.approx((math.radians(-85), math.radians(80)), rel=1e-15)
    assert (l2.pred, l2.d) == (1, 2.0)
    assert l2.theta == pytest.approx(math.radians(211.21), rel=1e-15)
    assert l2.limits == pytest.approx((math.radians(185), math.radians(355)), rel=1e-15)
    assert l6.gamma == pytest.approx(2 * math.pi / 3, rel=1e-15) and l6.epsilon == 0.0
    assert r.children(0) == [1, 6] and r.children(1) == [2]
    # the graphics files do not exist here: warnings naming file and line, not errors
    assert len(doc.warnings) == 2 and "platform.dxf" in doc.warnings[0] and ":9:" in doc.warnings[0]
    assert "bras.nff" in doc.warnings[1] and ":21:" in doc.warnings[1]


def test_parameters_any_order_omitted_are_zero_and_type_words():
    """Parameters in any order, omitted = 0; type 1/prismatic, 0/fixed, 2/revolute."""
    doc = parse_raff("""RAFF t
    robot a {
      link 1 { pred 0 type prismatic parameters { epsilon 250 r 100 } limits { 0 500 } }
      link 2 { pred 1 type 1 }
      link 3 { pred 2 type 0 parameters { gamma -90 } }
      link 4 { type fixed pred 3 }
      link 5 { pred 4 }
    }""")
    ls = doc.robots["a"].links
    assert [ls[i].joint for i in range(1, 6)] == ["prismatic", "prismatic", "fixed", "fixed", "revolute"]
    assert (ls[1].epsilon, ls[1].r, ls[1].theta, ls[1].d, ls[1].alpha, ls[1].gamma) == (0.25, 0.1, 0, 0, 0, 0)
    assert ls[1].limits == (0.0, 0.5)
    assert ls[3].gamma == -math.pi / 2
    assert ls[5].limits is None


def test_frames_share_the_id_space_and_may_carry_frames():
    """Extension `frame N`: fixed frames with pred, parameters; a frame may hang on a frame."""
    doc = parse_raff("""RAFF t robot a {
      link 1 { pred 0 parameters { d 100 } }
      frame 7 { pred 1 parameters { r 50 } }
      frame 8 { pred 7 }
    }""")
    r = doc.robots["a"]
    assert set(r.frames) == {7, 8} and r.frames[7].r == 0.05 and r.frames[8].pred == 7
    assert r.node(7).movable is False and r.children(7) == [8]


def test_loop_kinds_actuated_color_scale_device_baud():
    """The documented extensions: kind, actuated, color (both forms), scale, device, baud."""
    doc = parse_raff("""RAFF t
    sensor 1 { port "/dev/ttyS0" device magellan baud 9600 translation 2 rotation 0 }
    sensor 2 { }
    robot a {
      base { color "#ff8000" scale 25.4 }
      link 1 { pred 0 actuated color { 10 20 30 } }
      link 2 { pred 1 scale 1000 }
      link 3 { pred 0 }
      constraint { link 2 frame 3 kind revolute }
      constraint { link 1 link 3 kind spherical }
      constraint { link 2 link 3 }
      constraint { link 2 sensor ( 0 1 2 ) }
    }""", base_dir="/nonexistent")
    r = doc.robots["a"]
    assert r.base.color == (255, 128, 0) and r.base.mesh_scale == 0.0254
    assert r.links[1].actuated and r.links[1].color == (10, 20, 30)
    assert r.links[2].mesh_scale == 1.0 and r.links[3].mesh_scale == 0.001
    assert [(lp.a, lp.b, lp.kind) for lp in r.loops] == [(2, 3, "revolute"), (1, 3, "spherical"), (2, 3, "rigid")]
    s1, s2 = doc.sensors[1], doc.sensors[2]
    assert (s1.device, s1.baud, s1.translation, s1.rotation) == ("magellan", 9600, 2, 0)
    assert (s2.device, s2.port, s2.translation, s2.rotation) == ("gizmo", None, 3, 3)


def test_comments_both_kinds_and_quoted_names_and_escapes():
    """`//` and `/* */` comments anywhere; strings with \\" escapes; several robots in file order."""
    doc = parse_raff('/* lead */ RAFF "my doc" // c\n robot b { /* x { */ } robot "a b" { path "/m/\\"q\\"" }')
    assert doc.name == "my doc" and list(doc.robots) == ["b", "a b"]
    assert doc.robots["a b"].path == Path('/m/"q"')


def test_relative_path_resolves_against_the_file_folder(tmp_path):
    """Relative paths are relative to the RAFF file; existing files give no warning."""
    (tmp_path / "meshes").mkdir()
    (tmp_path / "meshes" / "a.stl").write_text("solid a\nendsolid a\n")
    (tmp_path / "b.stl").write_text("solid b\nendsolid b\n")
    f = tmp_path / "r.raff"
    f.write_text('RAFF t robot a { path "meshes" base { filename { "a.stl" } } }\n'
                 'robot c { link 1 { pred 0 filename { "b.stl" "missing.stl" } } }')
    doc = load_raff(f)
    assert doc.robots["a"].base.filenames == [tmp_path / "meshes" / "a.stl"]
    assert doc.robots["c"].links[1].filenames == [tmp_path / "b.stl", tmp_path / "missing.stl"]
    assert len(doc.warnings) == 1 and "missing.stl" in doc.warnings[0]
    assert doc.warnings[0].startswith(f"{f}:2:")


def test_crlf_line_endings_count_lines_like_lf():
    """Windows files: line numbers in errors are those an editor shows."""
    with pytest.raises(RaffError) as e:
        parse_raff("RAFF t\r\nrobot a {\r\n  link 1 { prd 0 }\r\n}\r\n")
    assert (e.value.line, e.value.column) == (3, 12)


def test_home_on_the_limit_is_accepted():
    """Limits are inclusive: theta exactly at a bound is inside."""
    doc = parse_raff("RAFF t robot a { link 1 { pred 0 parameters { theta 80 } limits { -85 80 } } }")
    lo, hi = doc.robots["a"].links[1].limits
    assert doc.robots["a"].links[1].theta == hi


def test_keywords_are_the_grammars_keyword_terminals():
    """KEYWORDS (used by the writer to decide which names to quote) lists exactly the
    grammar's keyword terminals."""
    from cinegen_app.raff.grammar import lexer
    from cinegen_app.raff.lexer import KEYWORDS
    assert sorted(KEYWORDS) == sorted(lexer().keywords)


def test_a_robot_named_like_a_keyword_round_trips_quoted():
    from cinegen_app import write_raff
    doc = parse_raff('RAFF "box" robot "sphere" { link 1 { pred 0 } }')
    text = write_raff(doc)
    assert text.startswith('RAFF "box"') and 'robot "sphere" {' in text
    assert parse_raff(text) == doc
