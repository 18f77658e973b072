"""Joint extensions: speed and acceleration limits, and mimic joints.

Truth: the unit definitions (1 mm = 1e-3 m, 1 deg = pi/180 rad) and the mimic rules
in docs/raff.md, applied by hand to the literal files below.
"""

import math

from cinegen_app import Document, Link, Robot, parse_raff, write_raff
from cinegen_app.model import Mimic

DEG = math.pi / 180


def test_speed_limits_are_converted_in_the_joint_units():
    r = parse_raff("""RAFF t robot a {
      link 1 { pred 0 velocity 180 acceleration 720 }
      link 2 { pred 1 type prismatic velocity 250 acceleration 1500 }
      link 3 { pred 2 }
    }""").robots["a"]
    assert (r.links[1].velocity, r.links[1].acceleration) == (180 * DEG, 720 * DEG)
    assert (r.links[2].velocity, r.links[2].acceleration) == (0.25, 1.5)
    assert (r.links[3].velocity, r.links[3].acceleration) == (None, None)


def test_type_after_velocity_still_picks_the_unit():
    """Fields are in any order: `type prismatic` after `velocity` makes it mm/s."""
    r = parse_raff("RAFF t robot a { link 1 { velocity 100 pred 0 type 1 } }").robots["a"]
    assert r.links[1].velocity == 0.1


def test_mimic_defaults_and_units():
    """offset in the joint's units (deg for revolute, mm for prismatic); multiplier unitless."""
    r = parse_raff("""RAFF t robot a {
      link 1 { pred 0 }
      link 2 { pred 1 mimic { link 1 } }
      link 3 { pred 1 mimic { offset 30 multiplier -0.5 link 1 } }
      link 4 { pred 0 type prismatic }
      link 5 { pred 4 type prismatic mimic { link 4 multiplier 2 offset 10 } }
    }""").robots["a"]
    assert r.links[1].mimic is None
    assert r.links[2].mimic == Mimic(master=1, multiplier=1.0, offset=0.0)
    assert r.links[3].mimic == Mimic(master=1, multiplier=-0.5, offset=30 * DEG)
    assert r.links[5].mimic == Mimic(master=4, multiplier=2.0, offset=0.01)


def test_mimic_chain_without_a_loop_is_accepted():
    """3 follows 2 follows 1 (1 is free): allowed; only loops are refused."""
    r = parse_raff("""RAFF t robot a {
      link 1 { pred 0 actuated }
      link 2 { pred 1 mimic { link 1 } }
      link 3 { pred 2 mimic { link 2 multiplier 2 } }
    }""").robots["a"]
    assert (r.links[2].mimic.master, r.links[3].mimic.master) == (1, 2)
    assert r.links[1].actuated and r.links[1].mimic is None


def test_joint_extensions_round_trip_exactly():
    """Awkward floats survive write -> parse bit for bit."""
    link = Link(id=1, pred=0, velocity=0.1 + 0.2, acceleration=math.pi / 7, name="j1", node_name="b1")
    link2 = Link(id=2, pred=1, mimic=Mimic(master=1, multiplier=1 / 3, offset=-math.e / 100))
    doc = Document(name="t", robots={"a": Robot(name="a", links={1: link, 2: link2})})
    text = write_raff(doc)
    back = parse_raff(text)
    assert back == doc
    assert back.robots["a"].links[2].mimic.multiplier == 1 / 3
    assert write_raff(back) == text
