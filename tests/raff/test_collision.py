"""Collision shapes of nodes, obstacles, and allowed self-collision pairs.

Truth: the shape and pose definitions in docs/raff.md and the unit definitions
(mm -> m, deg -> rad), applied by hand to the literal files below.
"""

import math

from cinegen_app import Document, Robot, parse_raff, write_raff
from cinegen_app.model import CollisionShape, Obstacle

DEG = math.pi / 180


def test_collision_shapes_keep_file_order_in_si():
    r = parse_raff("""RAFF t robot a {
      link 1 { pred 0 collision { sphere { 0 0 10 5 } capsule { 0 0 0 100 0 0 20 } sphere { 1 2 3 4 } } }
      frame 2 { pred 1 collision { } }
    }""").robots["a"]
    assert r.links[1].collision == [
        CollisionShape("sphere", (0.0, 0.0, 0.01), (0.0, 0.0, 0.01), 0.005),
        CollisionShape("capsule", (0.0, 0.0, 0.0), (0.1, 0.0, 0.0), 0.02),
        CollisionShape("sphere", (0.001, 0.002, 0.003), (0.001, 0.002, 0.003), 0.004)]
    assert r.frames[2].collision == [] and r.base.collision == []


def test_obstacles_top_level_and_per_robot():
    doc = parse_raff("""RAFF t
    obstacle 10 { box { 1000 800 20 } }
    robot a { obstacle 2 { pose { 100 -200 300 90 -45 180 } capsule { 0 50 } } }
    robot b { obstacle 3 { sphere { 75 } } }
    """)
    assert doc.obstacles == [Obstacle(10, "box", (1.0, 0.8, 0.02))]
    (o2,) = doc.robots["a"].obstacles
    assert (o2.kind, o2.size, o2.xyz) == ("capsule", (0.0, 0.05), (0.1, -0.2, 0.3))
    assert o2.rpy == (90 * DEG, -45 * DEG, 180 * DEG)
    assert doc.robots["b"].obstacles == [Obstacle(3, "sphere", (0.075,))]


def test_allowed_pairs_in_file_order():
    r = parse_raff("""RAFF t robot a {
      link 1 { pred 0 } link 2 { pred 1 } frame 3 { pred 2 }
      allow_collision 2 1
      allow_collision 0 3
    }""").robots["a"]
    assert r.allowed_collisions == [(2, 1), (0, 3)]


def test_shapes_obstacles_and_pairs_round_trip_exactly():
    robot = parse_raff("RAFF t robot a { link 1 { pred 0 } frame 2 { pred 1 } }").robots["a"]
    robot.links[1].collision = [CollisionShape("capsule", (0.1 / 3, -0.0, 1e-7), (0.25, 0.5, -0.125), 0.3 / 7)]
    robot.base.collision = [CollisionShape("sphere", (0.0, 0.1, 0.2), (0.0, 0.1, 0.2), 0.015)]
    robot.obstacles = [Obstacle(5, "box", (0.1, 0.2, 0.3), xyz=(0.0, 0.0, 1 / 9), rpy=(math.pi / 3, 0.0, -1.0))]
    robot.allowed_collisions = [(0, 1), (2, 0)]
    doc = Document(name="t", robots={"a": robot}, obstacles=[Obstacle(1, "sphere", (0.05,))])
    text = write_raff(doc)
    back = parse_raff(text)
    assert back == doc
    assert write_raff(back) == text


def test_identity_pose_is_not_written():
    doc = Document(name="t", robots={"a": Robot(name="a")}, obstacles=[Obstacle(1, "sphere", (0.05,))])
    assert "obstacle 1 { sphere { 50.0 } }" in write_raff(doc).splitlines()
