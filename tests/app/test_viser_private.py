"""The fast pose path (scene/viser_private.py): in use with the installed viser, equivalent to viser's
own setters, and the only module touching viser's private API.

Truths: viser's public setters (the message they queue and the state they leave), the path
counters, and the source files of the package."""

from __future__ import annotations

import re
from pathlib import Path
from types import SimpleNamespace

import numpy as np

import polling
import pytest
import viser

from cinegen_app.scene import viser_private as fastpose
from cinegen_app.scene.app import App, Source
from cinegen_app.scene.drawing.publisher import NodePoses

REPO = Path(__file__).resolve().parents[2]
PACKAGE = REPO / "cinegen_app"
PRIVATE = re.compile(r"\._impl\b|_queue_scene_message|viser\._messages|from\s+viser\s+import\s+_messages|"
                     r"_websock_server|_live_connections|_handle_incoming_message|_broadcast_buffer|"
                     r"_gui_input_handle_from_uuid|_handle_from_transform_controls_name")


@pytest.fixture()
def server():
    s = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        yield s
    finally:
        s.stop()


def _record(h):
    """Record the messages queued for handle `h` (wrapping its server's queue)."""
    api = h._impl.api
    real = api._queue_scene_message
    sent = []

    def queue(msg):
        sent.append(msg)
        return real(msg)
    api._queue_scene_message = queue
    return sent


def test_fast_path_is_in_use_with_the_installed_viser(server):
    """A frame of a real server goes through the fast path (fast counter up, fallback not),
    a non-viser object through the setter (fallback counter up): the counters tell them apart."""
    h = server.scene.add_frame("/f", position=(0.0, 0.0, 0.0))
    assert fastpose.fast_path_ok(h)
    fastpose.counts.reset()
    fastpose.set_position(h, (0.1, 0.2, 0.3))
    fastpose.set_wxyz(h, (0.0, 1.0, 0.0, 0.0))
    assert (fastpose.counts.fast, fastpose.counts.fallback) == (2, 0)
    np.testing.assert_allclose(h.position, [0.1, 0.2, 0.3])
    np.testing.assert_allclose(h.wxyz, [0.0, 1.0, 0.0, 0.0])
    other = SimpleNamespace(position=None, wxyz=None)
    fastpose.set_position(other, (1.0, 2.0, 3.0))
    assert other.position == (1.0, 2.0, 3.0)
    assert (fastpose.counts.fast, fastpose.counts.fallback) == (2, 1)


def test_fast_path_queues_what_the_setter_queues(server):
    """Truth: viser's setter: `h.position = p` and the fast path queue a message of the same
    type for the same node with the same value."""
    h = server.scene.add_frame("/g", position=(0.0, 0.0, 0.0))
    sent = _record(h)
    h.position = (0.5, 0.0, 0.0)
    h.wxyz = (0.0, 0.0, 1.0, 0.0)
    fastpose.set_position(h, (0.0, 0.5, 0.0))
    fastpose.set_wxyz(h, (0.0, 0.0, 0.0, 1.0))
    assert [type(m) for m in sent[2:]] == [type(m) for m in sent[:2]]
    assert [m.name for m in sent] == ["/g"] * 4
    np.testing.assert_allclose(sent[2].position, (0.0, 0.5, 0.0))
    np.testing.assert_allclose(sent[3].wxyz, (0.0, 0.0, 0.0, 1.0))


def test_a_removed_node_falls_back_to_the_setter(server):
    h = server.scene.add_frame("/r")
    h.remove()
    assert not fastpose.fast_path_ok(h)


def test_the_publisher_uses_the_fast_path(server):
    """A publish of the robot's link nodes through a real server moves them by the fast path
    only (the scene's hot path; a viser upgrade breaking it fails here)."""
    fourbar = REPO / "robots" / "fourbar.raff"
    app = App(server, [Source("fourbar.raff", fourbar)], rate=200, watch=False)
    try:
        r = app.robots[0]
        r.engine.stop()
        app.publish_once()
        fastpose.counts.reset()
        r.engine.set_q(r.engine.q + 0.05)
        app.publish_once()  # or the app's publisher thread, woken by the change, got there first
        polling.wait_until(lambda: fastpose.counts.fast > 0, 5, "the moved nodes published")
        assert fastpose.counts.fallback == 0, fastpose.counts
        poses = r.engine.poses()
        for nid, h in r.view.node_handles.items():
            np.testing.assert_allclose(h.position, poses[nid][:3, 3], atol=1e-12)
    finally:
        app.close()


def test_node_poses_sends_only_what_moved(server):
    """NodePoses against its own reference: an unchanged pose sends nothing, a moved
    position sends one part."""
    h = server.scene.add_frame("/n")
    T = np.eye(4)
    poses = NodePoses()
    poses.track({1: ("/n", h)}, {1: T})
    assert poses.publish({1: T}) == 0
    fastpose.counts.reset()
    T2 = T.copy()
    T2[0, 3] = 0.01
    assert poses.publish({1: T2}) == 1
    assert fastpose.counts.fast == 1  # the position only
    np.testing.assert_allclose(h.position, [0.01, 0.0, 0.0])


def test_no_other_module_uses_viser_private_api():
    users = sorted(str(p.relative_to(REPO)) for p in PACKAGE.rglob("*.py")
                   if PRIVATE.search(p.read_text(encoding="utf-8")))
    assert users == ["cinegen_app/scene/viser_private.py"], users
