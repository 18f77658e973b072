"""`cinegen check`: per-robot counts and the Grübler-style mobility, exit status.

Truth: counts done by hand on the literal files below; mobility = joint
variables - (6, 5, 3) per (rigid, revolute, spherical) loop closure.
"""

import argparse

from cinegen_app.cli import main as cli_main
from cinegen_app.commands.check import main

DELTA_LIKE = """RAFF t
sensor 1 { }
robot p {
  link 1 { pred 0 actuated }   link 2 { pred 1 }   link 3 { pred 2 type 0 }
  link 4 { pred 0 actuated }   link 5 { pred 4 type prismatic }
  link 6 { pred 5 }
  frame 9 { pred 3 }
  constraint { link 6 frame 9 kind spherical }
  constraint { link 2 link 6 kind revolute }
  constraint { link 2 sensor ( 0 1 ) }
}
robot q { link 1 { pred 0 } }
"""


def run(tmp_path, capsys, text, name="f.raff"):
    f = tmp_path / name
    f.write_text(text)
    rc = main(argparse.Namespace(files=[str(f)]))
    return rc, capsys.readouterr()


def test_counts_and_mobility(tmp_path, capsys):
    rc, out = run(tmp_path, capsys, DELTA_LIKE)
    assert rc == 0
    lines = [x.strip() for x in out.out.splitlines()]
    p = lines.index("robot p")
    assert lines[p + 1] == "links:    6"
    assert lines[p + 2] == "joints:   5 (revolute 4, prismatic 1, actuated 2; fixed 1)"
    assert lines[p + 3] == "frames:   1"
    assert lines[p + 4] == "loops:    2 (rigid 0, revolute 1, spherical 1)"
    assert lines[p + 5].startswith("sensors:  1 sensor constraint(s); node 2 follows 0 or 1")
    # Grübler: 5 joint variables - (3 spherical + 5 revolute) = -3 (the rank-based count of
    # this degenerate all-zero geometry is checked on real mechanisms below)
    assert lines[p + 6].startswith("mobility: ")
    assert lines[p + 6].endswith("Grübler count -3 = 5 - 8)")
    q = lines.index("robot q")
    assert lines[q + 6].startswith("mobility: 1 ")


def test_errors_exit_nonzero_and_show_the_location(tmp_path, capsys):
    rc, out = run(tmp_path, capsys, "RAFF t\nrobot a { link 1 { pred 7 } }\n", "bad.raff")
    assert rc == 1
    assert f"{tmp_path / 'bad.raff'}:2:25: pred of link 1 is 7" in out.err


def test_warnings_do_not_fail_and_cli_dispatches(tmp_path, capsys):
    f = tmp_path / "w.raff"
    f.write_text('RAFF t robot a { base { filename { "nothere.stl" } } }')
    g = tmp_path / "ok.raff"
    g.write_text("RAFF t robot a { }")
    assert cli_main(["check", str(f), str(g)]) == 0
    out = capsys.readouterr()
    assert "warning: graphics file not found" in out.err and "nothere.stl" in out.err
    assert out.out.count(": ok") == 2
    assert cli_main(["check", str(g), str(tmp_path / "missing.raff")]) == 1


def test_rank_mobility_of_classic_mechanisms(capsys):
    """Truth: textbook mobilities — planar four-bar 1 (Grübler 3 - 5 = -2 is wrong for it),
    Delta 3 (translations), Stewart-Gough 6, Panda 7 (no loops)."""
    import pathlib
    robots = pathlib.Path(__file__).resolve().parents[2] / "robots"
    expected = {"fourbar.raff": 1, "minidelta.raff": 3, "stewart.raff": 6, "panda.raff": 7}
    for name, mob in expected.items():
        assert main(argparse.Namespace(files=[str(robots / name)])) == 0
        out = capsys.readouterr().out
        line = next(x.strip() for x in out.splitlines() if x.strip().startswith("mobility:"))
        assert line.startswith(f"mobility: {mob} "), (name, line)


def test_mimic_joints_are_not_variables_and_extensions_are_listed(tmp_path, capsys):
    """Two fingers, one mimicking the other: 1 joint variable (by hand); shapes, obstacles
    and allowed pairs are counted from the literal file."""
    text = """RAFF g
obstacle 1 { box { 10 10 10 } }
robot hand {
  link 1 { pred 0 type prismatic collision { sphere { 0 0 0 5 } capsule { 0 0 0 0 0 9 2 } } }
  link 2 { pred 0 type prismatic mimic { link 1 multiplier -1 } collision { sphere { 0 0 0 5 } } }
  obstacle 2 { sphere { 3 } }
  obstacle 3 { sphere { 4 } }
  allow_collision 1 2
}
"""
    rc, out = run(tmp_path, capsys, text)
    assert rc == 0
    lines = [x.strip() for x in out.out.splitlines()]
    assert lines[1].endswith("1 shared obstacle(s)")
    mob = next(x for x in lines if x.startswith("mobility:"))
    assert mob.endswith("Grübler count 1 = 1 - 0)")
    assert "mimic:    link 2 = -1 * link 1" in lines
    assert "collision: 3 shape(s) on 2 node(s)" in lines
    assert "obstacles: 2 (sphere 2)" in lines
    assert "allowed collision pairs: 1-2" in lines
