"""Node and joint names: `name` and `body`, and references to nodes by quoted name.

Truth: the naming rules in docs/raff.md (node names first, then joint names) applied
by hand to the literal files below.
"""

import pytest

from cinegen_app import RaffError, parse_raff, write_raff

NAMED = """RAFF t
sensor 1 { }
robot arm {
  base { name "world" }
  link 1 { pred 0 name "shoulder" body "upper_arm" }
  link 2 { pred 1 name "elbow" body "forearm" parameters { d 300 } }
  frame 3 { pred 2 name "tool" parameters { d 250 } }
  link 4 { pred 0 name "tool" body "other" }
  constraint { link "tool" sensor ( 0 1 ) }
  constraint { frame "tool" link "upper_arm" kind spherical }
  allow_collision "world" "elbow"
}
"""


def test_names_go_to_their_model_fields():
    r = parse_raff(NAMED).robots["arm"]
    assert r.base.name == "world"
    assert (r.links[1].name, r.links[1].node_name) == ("shoulder", "upper_arm")
    assert r.links[1].joint_name == "shoulder"
    assert r.frames[3].name == "tool"


def test_references_by_name_resolve_to_ids():
    """'tool' is both frame 3's node name and link 4's joint name: the node name wins;
    'elbow' is only a joint name, so it stands for link 2; 'world' is the base."""
    r = parse_raff(NAMED).robots["arm"]
    assert [(c.node, c.sensors) for c in r.sensor_constraints] == [(3, (0, 1))]
    assert [(lp.a, lp.b, lp.kind) for lp in r.loops] == [(3, 1, "spherical")]
    assert r.allowed_collisions == [(0, 2)]


def test_named_references_are_written_as_ids_and_round_trip():
    doc = parse_raff(NAMED)
    text = write_raff(doc)
    assert 'constraint { link 3 sensor ( 0 1 ) }' in text and "allow_collision 0 2" in text
    assert 'name "shoulder"' in text and 'body "upper_arm"' in text
    assert parse_raff(text) == doc


def test_a_link_without_name_keeps_the_default_joint_name():
    r = parse_raff("RAFF t robot a { link 7 { pred 0 } }").robots["a"]
    assert r.links[7].name is None and r.links[7].joint_name == "joint7"


def test_joint_name_and_node_name_may_be_equal():
    """Joint names and node names are separate sets (as in URDF)."""
    r = parse_raff('RAFF t robot a { link 1 { pred 0 name "x" body "x" } }').robots["a"]
    assert r.links[1].name == r.links[1].node_name == "x"


def test_names_may_hold_any_character_but_a_line_break():
    name = 'arm/link "7" \\ é'
    doc = parse_raff("RAFF t robot a { frame 1 { pred 0 name \"arm/link \\\"7\\\" \\\\ é\" } }")
    assert doc.robots["a"].frames[1].name == name
    assert parse_raff(write_raff(doc)) == doc


def test_unknown_name_suggests_the_closest_one():
    with pytest.raises(RaffError) as e:
        parse_raff(NAMED.replace('link "upper_arm" kind', 'link "upperarm" kind'))
    assert "unknown node name 'upperarm' in robot arm; did you mean 'upper_arm'?" == e.value.message
    assert e.value.line == 10
