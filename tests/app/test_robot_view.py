"""RobotView: the documented node names, the robot standing on the grid, warning tints of graphics files.

Truths: docs/scene.md (node names), the RAFF file's geometry placed independently with trimesh
and kin.forward, and the status colours."""

from __future__ import annotations

import time

import numpy as np
import pytest

from cinegen_app import load_raff
from scene_sessions import MINIDELTA, delta, delta_app, handle_pos, wait_until, world_points_at_home  # noqa: F401 (fixtures)


def test_node_names_follow_the_documented_scheme(delta):
    """Truth: docs/scene.md: /robots/<robot>/base, /links/<id> for every link and frame,
    /gizmos/<id> for the sensor-constrained platform (node 30)."""
    app, v = delta
    rob = load_raff(MINIDELTA).robots["minidelta"]
    assert v.root == "/robots/minidelta"
    names = {v.node_name(n) for n in v.view.node_handles}
    assert "/robots/minidelta/base" in names
    for nid in list(rob.links) + list(rob.frames):
        assert f"/robots/minidelta/links/{nid}" in names
    assert v.constraints[30].handle.name == "/robots/minidelta/gizmos/30"
    # translation-only sensor (rotation 0): the rotation rings are hidden
    assert v.constraints[30].handle.disable_rotations is True


def test_the_delta_stands_on_the_grid_and_link_poses_stay_in_the_base_frame(delta):
    """Truth: the MiniDelta hangs below its base (platform at z = -200 mm at home, RAFF file
    comment): its placement frame lifts it so that its lowest vertex is on the grid (z = 0,
    within 0.1 mm), the placement is a pure translation, and the link nodes keep their
    base-frame poses (kin.forward at home)."""
    app, v = delta
    pts = world_points_at_home(v)
    assert abs(pts[:, 2].min()) < 1e-4
    root = np.asarray(v.view.root_handle.position)
    assert root[2] > 0.2  # at least the 200 mm of the platform below the base
    np.testing.assert_allclose(v.view.root_handle.wxyz, [1, 0, 0, 0])
    wait_until(lambda: np.allclose(handle_pos(v.view.node_handles[30]), v.engine.poses()[30][:3, 3], atol=1e-9),
               what="platform published")
    np.testing.assert_allclose(handle_pos(v.view.node_handles[30]), [0.0, 0.0, -0.2], atol=1e-6)


def test_warning_colour_tints_a_graphics_file_link(delta):
    """Truth: docs/app.md: a link more than 5 mm from its gizmo for 0.3 s is unreachable (red);
    the MiniDelta's link 1 is drawn from bras.nff (no generated body), so the file's mesh
    itself takes the warning colour (a halo when the file has its own colours), and its own
    colour again once reachable."""
    from cinegen_app.geometry import meshes as M
    app, v = delta
    v.on_link_click(1)
    c = v.constraints[1]
    (mname, mh, color, mesh), = v.view.file_meshes[1]

    def shown():  # the colour the file is drawn in: its own tint, or the halo's when it has own colours
        if color is not None:
            return tuple(mh.color)
        h = v.view.halos.get(mname)
        return tuple(h.color) if h is not None and h.visible else None

    assert shown() == (tuple(color) if color is not None else None)
    far = v.engine.poses()[1].copy()
    far[:3, 3] += [0.0, 0.0, 0.5]  # half a metre above the motor: out of reach
    c.gizmo_sensor.push_matrix(far)
    wait_until(lambda: v.engine.target(1) is not None and abs(v.engine.target(1)[2, 3] - far[2, 3]) < 1e-9,
               what="far target")
    with app.build_lock:
        v.update_warnings(time.monotonic())
        v.update_warnings(time.monotonic() + 1.0)
    assert c.level == "unreachable" and shown() == tuple(M.ERROR_COLOR)
    v.remove_constraint(1)
    v.engine.reset()
    v.add_constraint(1, (), runtime=True)
    v.update_warnings(time.monotonic() + 2.0)
    assert shown() == (tuple(color) if color is not None else None)
    v.remove_constraint(1)


def test_a_second_translucent_view_follows_its_own_poses(delta):
    """A second RobotView of the same robot (a measured-robot copy) under its own root: the
    documented names below that root, translucent meshes, and its nodes at the poses it is
    given (truth: kin.forward at another q), while the live view keeps the engine's poses."""
    from cinegen_app.scene.drawing.robot_view import RobotView
    app, v = delta
    ghost = RobotView(app.server, v.robot, f"{v.root}/measured", v.view.radius, opacity=0.4)
    try:
        with app.server.atomic():
            ghost.build(v.engine.poses())
        assert set(ghost.node_handles) == set(v.view.node_handles)
        assert {ghost.node_name(n) for n in ghost.node_handles if n} == \
            {f"/robots/minidelta/measured/links/{n}" for n in v.view.node_handles if n}
        assert ghost.body_meshes and all(m.opacity == pytest.approx(0.4) for m, _ in ghost.body_meshes.values())
        other = v.kin.forward(v.engine.home + 0.05)
        with app.server.atomic():
            assert ghost.publish(other) > 0
        for nid, h in ghost.node_handles.items():
            np.testing.assert_allclose(h.position, other[nid][:3, 3], atol=1e-12)
        live = v.engine.poses()
        for nid, h in v.view.node_handles.items():
            np.testing.assert_allclose(h.position, live[nid][:3, 3], atol=1e-9)
    finally:
        ghost.remove()
