"""The constraint set of a live robot: gizmo updates after a removal and warning colours during one.

Truths: the engine's attachments (a removed constraint leaves no target behind) and the
link's own colour (no constraint, no warning)."""

from __future__ import annotations

import time

from fourbar_session import barrier, fb  # noqa: F401 (the fixture)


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
    cl.drag_update(name, pose)
    cl.drag_end(name)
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
