"""Clicked gizmos are position goals; their "full pose" checkbox makes them full-pose goals.

Truths: the client's mirror of the scene (the gizmo's rotation rings, `disable_rotations`) and
GUI, the engine's attachments (dof driven) and its FK (no jump when switching), the RAFF
file's declared sensor (the Panda's hand: translation 3, rotation 3)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import viser

import polling
from cinegen_app import load_raff
from cinegen_app.client import Client
from cinegen_app.scene.app import App, Source

REPO = Path(__file__).resolve().parents[2]
PANDA = REPO / "robots" / "panda.raff"
ELBOW, HAND = 4, 8


@pytest.fixture()
def panda():
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    app = App(server, [Source("panda.raff", PANDA, load_raff(PANDA))], rate=500, watch=False)
    try:
        with Client.connect(f"http://127.0.0.1:{server.get_port()}") as cl:
            cl.wait_for_scene()
            yield app, app.robots[0], cl
    finally:
        app.close()
        server.stop()


def click_link(cl, nid):
    meshes = [n for n in cl.nodes() if n.startswith(f"/robots/panda/links/{nid}/")
              and (cl.node(n).type or "").startswith("Mesh")]
    assert meshes, f"no mesh drawn for link {nid}"
    cl.click(meshes[0])


def test_clicked_link_is_a_position_goal_and_can_become_a_full_pose(panda):
    app, v, cl = panda
    giz = f"/robots/panda/gizmos/{ELBOW}"
    click_link(cl, ELBOW)
    polling.wait_until(lambda: cl.has_node(giz), 10, "elbow gizmo")
    assert cl.node(giz).props.get("disable_rotations") is True  # rotation rings hidden
    assert v.engine.attachments()[ELBOW][1:] == (3, 0)  # 3 translations, no rotation
    # the declared hand sensor keeps its declared dof (translation 3, rotation 3)
    spec = v.doc.sensors[1]
    assert (spec.translation, spec.rotation) == (3, 3)
    assert cl.node(f"/robots/panda/gizmos/{HAND}").props.get("disable_rotations") is False
    assert f"full pose {HAND}" not in cl.gui_labels()  # declared: no switch
    polling.wait_until(lambda: f"full pose {ELBOW}" in cl.gui_labels(), 5, "full pose checkbox")
    assert cl.gui_value(f"full pose {ELBOW}") is False

    q_before = v.engine.q
    cl.set_value(f"full pose {ELBOW}", True)
    polling.wait_until(lambda: v.engine.attachments()[ELBOW][1:] == (3, 3), 5, "full-pose goal")
    polling.wait_until(lambda: cl.node(giz).props.get("disable_rotations") is False, 5, "rotation rings shown")
    # no jump: the new full-pose target is where the elbow is
    T, tgt = v.engine.poses()[ELBOW], v.engine.target(ELBOW)
    assert np.allclose(T, tgt, atol=1e-9)
    polling.wait_until(lambda: v.engine.stats.idle, 5, "engine idle")
    assert np.allclose(v.engine.q, q_before, atol=1e-6)

    cl.set_value(f"full pose {ELBOW}", False)
    polling.wait_until(lambda: v.engine.attachments()[ELBOW][1:] == (3, 0), 5, "back to a position goal")
    polling.wait_until(lambda: cl.node(giz).props.get("disable_rotations") is True, 5, "rings hidden again")


def settle(v, tol=1e-6):
    """Wait until q stops moving (conflicting targets never converge: the solver keeps its
    best compromise)."""
    import time
    last = [v.engine.q]

    def still():
        time.sleep(0.2)
        q = v.engine.q
        ok = np.max(np.abs(q - last[0])) < tol
        last[0] = q
        return ok
    polling.wait_until(still, 15, "q settled")


def elbow_drag(v, cl, full: bool, delta) -> tuple[float, float]:
    """Drag the clicked elbow by `delta` with the hand held; (elbow motion, hand drift), m."""
    poses0 = v.engine.poses()
    giz = f"/robots/panda/gizmos/{ELBOW}"
    cl.set_value(f"full pose {ELBOW}", full)
    want = (3, 3) if full else (3, 0)
    polling.wait_until(lambda: v.engine.attachments()[ELBOW][1:] == want, 5, "goal kind")
    start = cl.pose(giz)
    steps = [start.copy() for _ in range(25)]
    for k, s in enumerate(steps, start=1):
        s[:3, 3] += np.asarray(delta) * k / len(steps)
    cl.drag(giz, steps, interval=0.02)
    settle(v)
    poses = v.engine.poses()
    elbow = float(np.linalg.norm(poses[ELBOW][:3, 3] - poses0[ELBOW][:3, 3]))
    hand = float(np.linalg.norm(poses[HAND][:3, 3] - poses0[HAND][:3, 3]))
    return elbow, hand


def test_a_position_goal_lets_the_elbow_swing_where_a_full_pose_locks_it(panda):
    """Truth: the engine's FK before and after a 50 mm sideways drag (y: out of the arm's
    plane, along its self-motion) with the hand's declared gizmo held: the elbow follows much
    further as a position goal than as a full-pose goal (whose orientation target locks the
    self-motion)."""
    app, v, cl = panda
    click_link(cl, ELBOW)
    polling.wait_until(lambda: f"full pose {ELBOW}" in cl.gui_labels(), 10, "elbow gizmo")
    v.set_choice(HAND, "gizmo")
    e_full, h_full = elbow_drag(v, cl, True, [0.0, 0.05, 0.0])
    v.engine.reset()
    settle(v)
    v.remove_constraint(ELBOW)
    click_link(cl, ELBOW)
    polling.wait_until(lambda: ELBOW in v.engine.attachments() and f"full pose {ELBOW}" in cl.gui_labels(),
                       10, "elbow gizmo again")
    e_pos, h_pos = elbow_drag(v, cl, False, [0.0, 0.05, 0.0])
    print(f"full pose: elbow {1000 * e_full:.1f} mm, hand {1000 * h_full:.1f} mm; "
          f"position: elbow {1000 * e_pos:.1f} mm, hand {1000 * h_pos:.1f} mm")
    assert e_pos >= 0.03  # the elbow swings (a 50 mm pull)
    assert e_pos > 5.0 * e_full  # a full-pose goal locks the self-motion
