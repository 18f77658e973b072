"""Allowed-collision matrix on the Panda: structure, home contact, random samples, file overrides."""

from __future__ import annotations

import copy

import numpy as np

from cinegen_app.collision import allowed_collision_matrix, format_matrix
from cinegen_app.collision.acm import rigid_bodies


def _brute_distance(kin, shapes, q, a, b, k=200):
    """Smallest surface distance by sampling points on both nodes' capsule axes."""
    poses = kin.forward(q)
    t = np.linspace(0.0, 1.0, k)

    def pts(nid):
        T = poses[nid]
        return [(T[:3, :3] @ (np.asarray(s.p1) + t[:, None] * (np.subtract(s.p2, s.p1))).T).T + T[:3, 3]
                for s in shapes[nid]], [s.radius for s in shapes[nid]]

    (PA, ra), (PB, rb) = pts(a), pts(b)
    return min(float(np.min(np.linalg.norm(x[:, None] - y[None], axis=-1))) - r1 - r2
               for x, r1 in zip(PA, ra) for y, r2 in zip(PB, rb))


def test_every_pair_is_classified_once(panda):
    _, kin, shapes, acm, _ = panda
    ids = sorted(shapes)
    allp = {(a, b) for i, a in enumerate(ids) for b in ids[i + 1:]}
    listed = set(acm.checked) | {(a, b) for a, b, _ in acm.excluded}
    assert listed == allp
    assert len(listed) == len(acm.checked) + len(acm.excluded)


def test_adjacent_links_are_excluded_as_adjacent(panda):
    robot, kin, shapes, acm, _ = panda
    body = rigid_bodies(robot)
    for a, b in acm.checked:
        assert robot.pred_of(body[b]) is None or body[robot.pred_of(body[b])] != body[a]
    # 4 is moved by joint 4 from link 3: adjacent; 5 from 4
    assert acm.reason(3, 4) == "adjacent" and acm.reason(4, 5) == "adjacent"
    assert acm.reason(8, 9) == "same body"  # both frames ride on link 7


def test_home_contacts_are_real(panda):
    _, kin, shapes, acm, _ = panda
    home = kin.home()
    home_pairs = [(a, b) for a, b, why in acm.excluded if why == "in contact at home"]
    assert home_pairs
    # "at home" is within twice the 10 mm contact tolerance (a pair starting at its margin)
    for a, b in home_pairs:
        assert _brute_distance(kin, shapes, home, a, b) <= 0.02 + 1e-3
    for a, b in acm.checked:
        assert _brute_distance(kin, shapes, home, a, b) > 0.02 - 1e-3


def test_never_pairs_stay_apart_in_fresh_samples(panda):
    _, kin, shapes, acm, _ = panda
    never = [(a, b) for a, b, why in acm.excluded if why == "never in contact"]
    assert never
    rng = np.random.default_rng(99)
    for q in rng.uniform(kin.limits[:, 0], kin.limits[:, 1], size=(20, kin.n)):
        for a, b in never:
            assert _brute_distance(kin, shapes, q, a, b, k=60) > -0.005


def test_file_override_and_report(panda):
    robot, kin, shapes, acm, _ = panda
    pair = acm.checked[0]
    r2 = copy.deepcopy(robot)
    r2.allowed_collisions = [(pair[1], pair[0])]
    from cinegen_app.kinematics import Kinematics
    acm2 = allowed_collision_matrix(Kinematics(r2), shapes, samples=200)
    assert acm2.reason(*pair) == "allowed in file"
    assert pair not in acm2.checked
    lines = format_matrix(acm2, r2)
    assert lines[0].startswith(f"self-collision: {len(acm2.checked)} pair(s) checked")
    assert any(f"{pair[0]}" in line and "allowed in file" in line for line in lines)
    assert sum("excluded" in line for line in lines[1:]) == len(acm2.excluded)


def test_summary_lines_for_check(panda):
    from cinegen_app.collision.acm import summary_lines
    robot, _, _, _, _ = panda
    lines = summary_lines(robot, samples=200)
    assert lines[0].startswith("self-collision: ") and "excluded" in lines[0]
    assert any("adjacent" in line for line in lines)
