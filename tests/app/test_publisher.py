"""The pose publisher: published link nodes follow the engine; a batch sets exactly the nodes that moved.

Truths: rigid-body geometry of the Delta (the loop-cut frames coincide, the platform follows a
reachable target) and the engine's poses."""

from __future__ import annotations

import time

import numpy as np

from scene_sessions import delta, delta_app, handle_pos, loop_gap, wait_until  # noqa: F401 (fixtures)


def test_gizmo_pose_moves_the_published_links_and_loops_stay_closed(delta):
    """Truth: a reachable 20 mm platform move: the published platform node reaches it within
    0.1 mm, the cut frames coincide (0.01 mm), the platform stays level (z axis = base z)."""
    app, v = delta
    c = v.constraints[30]
    p0 = handle_pos(v.view.node_handles[30])
    goal = p0 + np.array([0.02, -0.01, 0.015])
    assert c.gizmo_sensor.push_pose(goal, (1.0, 0.0, 0.0, 0.0))
    # (the publisher thread writes the handles one by one: wait for a consistent frame)
    wait_until(lambda: np.linalg.norm(handle_pos(v.view.node_handles[30]) - goal) < 1e-4 and loop_gap(v) < 1e-5,
               what="platform at goal, loops closed")
    time.sleep(0.1)
    with app.build_lock:  # the publisher holds it while it writes a frame
        assert loop_gap(v) < 1e-5
        assert np.linalg.norm(handle_pos(v.view.node_handles[30]) - goal) < 1e-4
    wxyz = np.array(v.view.node_handles[30].wxyz)
    from cinegen_app.sensors.gizmo import quat_wxyz_to_matrix
    np.testing.assert_allclose(quat_wxyz_to_matrix(wxyz)[:, 2], [0, 0, 1], atol=1e-6)
    # the motors moved (a Delta moves its platform with its three motors)
    q = v.engine.q
    assert np.max(np.abs(q[[v.joints.index(j) for j in (1, 11, 21)]] - v.engine.home[[v.joints.index(j) for j in (1, 11, 21)]])) > 1e-3


def test_publish_sets_exactly_the_nodes_that_moved(delta):
    """A batch sets the link nodes (and released gizmos) whose pose moved, so that their handles
    then hold the engine's poses, and reports how many; with nothing moved it sets none and
    reports 0 (no flush, and the publisher does not count it against the display rate)."""
    from cinegen_app.sensors.gizmo import matrix_to_quat_wxyz

    def moved_from(before_p, before_q, T):
        qe = matrix_to_quat_wxyz(T[:3, :3])
        return (np.abs(T[:3, 3] - before_p).max() > 1e-7
                or min(np.abs(qe - before_q).max(), np.abs(qe + before_q).max()) > 1e-7)

    app, v = delta
    wait_until(lambda: app.publish_once() == 0 and app.publish_once() == 0, what="idle publisher")
    v.engine.stop()
    try:
        with app.build_lock:  # the publisher thread waits: this thread's batch is the one
            q = v.engine.q
            q[0] += 0.05  # one motor: its arm moves, the rest of the tree does not
            v.engine.set_q(q, rezero=False)
            handles = dict(v.view.node_handles)
            handles["gizmo"] = v.constraints[30].handle
            before = {k: (handle_pos(h), np.array(h.wxyz, dtype=float)) for k, h in handles.items()}
            poses = v.engine.poses()
            poses["gizmo"] = poses[30]
            moved = [k for k in handles if moved_from(*before[k], poses[k])]
            n = app.publish_once()
            assert 0 < len(moved) < len(handles)
            assert n == len(moved)
            for k, h in handles.items():
                assert not moved_from(handle_pos(h), np.array(h.wxyz, dtype=float), poses[k]), k
            assert app.publish_once() == 0
    finally:
        v.engine.reset()
        v.engine.start()


def test_an_added_source_runs_in_every_batch(delta):
    """`Publisher.add_source`: the source is called inside each batch and its count is part of
    what `publish_once` reports; once removed it is not called (the background publisher may
    run batches too: removal under the build lock, which every batch holds)."""
    app, v = delta
    calls = []

    def source():
        calls.append(app.server)
        return 1
    app.publisher.add_source(source)
    try:
        n_before = len(calls)
        assert app.publish_once() >= 1
        assert len(calls) >= n_before + 1
    finally:
        with app.build_lock:
            app.publisher.remove_source(source)
            n_after = len(calls)
    app.publish_once()
    assert len(calls) == n_after


def test_an_urgent_change_is_published_without_waiting_for_the_display_period(monkeypatch):
    """Truth: the publisher's schedule, with a display period of 2 s: a change right after a batch
    waits for the period (no batch within 0.5 s); a change marked urgent (the answer to an
    operator's input) is published long before the period ends."""
    import threading

    from cinegen_app.scene.drawing import publisher as P

    monkeypatch.setattr(P, "DISPLAY_RATE_HZ", 0.5)

    class Server:
        def atomic(self):
            import contextlib
            return contextlib.nullcontext()

        def flush(self):
            pass

    batches = []
    changed, urgent, stop = threading.Event(), threading.Event(), threading.Event()
    pub = P.Publisher(Server(), changed, stop, threading.RLock(), lambda: [lambda: batches.append(time.monotonic()) or 1],
                      urgent=urgent)
    thread = threading.Thread(target=pub.run, daemon=True)
    thread.start()
    try:
        changed.set()  # idle before: at once
        wait_until(lambda: len(batches) == 1, what="first batch")
        t1 = batches[0]
        changed.set()  # within the display period, not urgent: waits for it
        time.sleep(0.5)
        assert len(batches) == 1
        urgent.set()
        changed.set()
        wait_until(lambda: len(batches) == 2, timeout=5.0, what="urgent batch")
        assert batches[1] - t1 < 1.5  # before the 2 s period ended
    finally:
        stop.set()
        thread.join(2.0)
