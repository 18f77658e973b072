"""The constraint set of a live robot: gizmo updates after a removal and warning colours during one.

Truths: the engine's attachments (a removed constraint leaves no target behind) and the
link's own colour (no constraint, no warning)."""

from __future__ import annotations

import time

import numpy as np

from cinegen_app.client import Client
from cinegen_app.rotations import matrix_to_quat_wxyz
from scene_sessions import barrier, delta, delta_app, fb, wait_until  # noqa: F401 (fixtures)


def test_late_gizmo_update_after_remove_does_not_reattach(fb):
    """Truth: constraints are added and removed at run time: once removed, a drag
    update still in flight from the browser must not put the node's target back in the engine."""
    app, v, cl = fb
    v.add_constraint(4, (), runtime=True)
    name = "/robots/fourbar/gizmos/4"
    cl.wait_for(lambda: "4" in cl.gizmos("fourbar"), what="gizmo 4")
    pose = cl.pose(name)
    cl.drag_start(name)
    barrier(app, cl)
    v.remove_constraint(4)
    assert 4 not in v.engine.attachments()
    pose[:3, 3] += [0.01, 0.0, 0.0]
    # sent as the browser would, its gizmo still on screen (this client may already have
    # received the removal, and its drag_update / drag_end look the gizmo up)
    wxyz = [float(x) for x in matrix_to_quat_wxyz(pose[:3, :3])]
    cl.send({"type": "TransformControlsUpdateMessage", "name": name, "wxyz": wxyz,
             "position": [float(x) for x in pose[:3, 3]], "owner": ""})
    cl.send({"type": "TransformControlsDragEndMessage", "name": name, "owner": ""})
    barrier(app, cl)
    assert 4 not in v.constraints
    assert 4 not in v.engine.attachments()


def test_a_constraint_removed_during_the_warning_update_leaves_the_link_its_colour(fb):
    """Truth: the warning colour shows a constraint that cannot be met (no
    constraint, no warning): the GUI thread colouring an unreachable target while another
    thread removes that constraint must not leave the link in the warning colour for good.
    The interleaving is forced: the removal happens inside the GUI thread's target read."""
    app, v, cl = fb
    v.engine.stop()
    try:
        c = v.add_constraint(4, (), runtime=True)
        far = v.engine.poses()[4].copy()
        far[:3, 3] += [0.2, 0.0, 0.0]
        v.engine.set_target(4, far)
        c.warn_since = time.monotonic() - 10.0
        real_target = v.engine.target

        def target_then_removed(node):
            out = real_target(node)
            if node == 4 and 4 in v.constraints:
                v.remove_constraint(4)  # "remove 4" pressed in between (its own thread)
            return out
        v.engine.target = target_then_removed
        try:
            v.update_warnings(time.monotonic())
        finally:
            del v.engine.target
        mesh, own = v.view.body_meshes[4]
        assert 4 not in v.constraints and 4 not in v.engine.attachments()
        assert tuple(mesh.color) == tuple(own), (mesh.color, own)
    finally:
        v.engine.reset()
        v.engine.start()


def test_click_attaches_a_gizmo_and_remove_detaches(delta):
    """Truth: docs/scene.md: clicking any link adds a runtime sensor constraint (gizmo at that link,
    listed in the GUI); "remove" takes it away again."""
    app, v = delta
    url = f"http://127.0.0.1:{app.server.get_port()}"
    with Client.connect(url) as cl:
        cl.wait_for_scene()  # the replay may deliver a node's newest pose after other nodes
        cl.wait_for(lambda: "minidelta" in cl.robots(), what="scene")
        cl.click("/robots/minidelta/links/2/geom/joint")
        cl.wait_for(lambda: "2" in cl.gizmos("minidelta"), what="gizmo on link 2")
        assert 2 in v.engine.attachments()
        cl.wait_for(lambda: "constraint 2" in cl.gui_labels(), what="constraint listed")
        cl.set_value("constraint 2", "free")
        wait_until(lambda: 2 not in v.engine.attachments(), what="link 2 free")
        cl.press("remove 2")
        cl.wait_for(lambda: "2" not in cl.gizmos("minidelta"), what="gizmo removed")
        assert 2 not in v.constraints


def test_a_world_drag_of_the_lifted_delta_gives_the_base_frame_target(delta):
    """Truth: frame composition: a gizmo dragged to a WORLD position p_w (the browser's view)
    sets the target p_w - placement in the robot base frame; an offset error in the lift
    would show as a target off by the lift (> 200 mm)."""
    app, v = delta
    url = f"http://127.0.0.1:{app.server.get_port()}"
    with Client.connect(url) as cl:
        cl.wait_for_scene()
        cl.wait_for(lambda: "30" in cl.gizmos("minidelta"), what="gizmo")
        world = cl.pose("/robots/minidelta/links/30")
        root = np.asarray(v.view.root_handle.position)
        np.testing.assert_allclose(world[:3, 3], v.engine.poses()[30][:3, 3] + root, atol=1e-6)
        goal = world.copy()
        goal[:3, 3] += [0.01, 0.0, -0.01]
        cl.drag("/robots/minidelta/gizmos/30", [goal])
        wait_until(lambda: v.engine.target(30) is not None
                   and np.linalg.norm(v.engine.target(30)[:3, 3] - (goal[:3, 3] - root)) < 1e-9,
                   what="base-frame target")


def test_a_client_the_app_does_not_allow_moves_nothing(fb):
    """Truth: the engine's targets and locks: with `App.allow` answering no, a gizmo drag
    leaves the target where it was (the gizmo is put back) and a joint slider locks nothing;
    the hook is asked with the client's id and the action."""
    app, v, cl = fb
    asked = []

    def deny(client_id, action, node=None):
        asked.append((client_id, action, node))
        return False
    name = "/robots/fourbar/gizmos/6"
    before = v.engine.target(6)
    app.allow = deny
    try:
        pose = cl.pose(name)
        pose[:3, 3] += [0.02, 0.0, 0.0]
        cl.drag_start(name)
        cl.drag_update(name, pose)
        cl.drag_end(name)
        cl.set_value("joint 2", 30.0)
        barrier(app, cl)
        np.testing.assert_allclose(v.engine.target(6), before, atol=1e-12)
        assert 2 not in v.engine.locks
        np.testing.assert_allclose(v.constraints[6].handle.position, v.constraints[6].last_pose[:3, 3], atol=1e-12)
        actions = {a for _, a, _ in asked}
        assert {"gizmo", "joint"} <= actions, asked
        assert all(cid is not None for cid, _, _ in asked)
    finally:
        del app.allow
        v.engine.reset()
