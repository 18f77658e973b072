"""`cinegen serve robots/panda.raff` driven through the headless client: dragging the flange, and
garbage from clients.

Truths: the target poses we send (the flange must end where we dragged it), the joint limits of the
RAFF file, joint values recovered from the published link poses with the Khalil-Kleinfinger
transform written in conftest (independent of cinegen_app.kinematics).
"""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from e2e_helpers import joint_values_from_poses, load_robot, settled

from cinegen_app.client import Client, ClientError

pytestmark = pytest.mark.e2e

ROOT = "/robots/panda"
GIZMO = f"{ROOT}/gizmos/8"
READY = 120.0  # s: a readiness bound a loaded 2-core machine stays far below
FLANGE = f"{ROOT}/links/8"


def _home(c: Client, timeout: float = 30.0) -> None:
    """Press "Reset to home" (and "free") until every joint recovered from the published poses is
    the file's home value (a server still working through a flooding client's backlog may move
    the robot again after a press)."""
    robot = load_robot("panda")
    home = {j: (link.theta if link.joint == "revolute" else link.r) for j, link in robot.links.items()
            if link.joint != "fixed"}

    def at_home() -> bool:
        try:
            q = joint_values_from_poses(robot, c.poses(), ROOT)
        except KeyError:
            return False
        return all(abs(q[j] - v) < 1e-6 for j, v in home.items())

    deadline = time.monotonic() + timeout
    while True:
        c.press("Reset to home")
        c.press("free")
        try:
            c.wait_for(at_home, timeout=2.0)
            return
        except ClientError:
            if time.monotonic() > deadline:
                raise AssertionError(f"the Panda is not back home {timeout} s after Reset to home") from None


def _wait_near(c: Client, name: str, target: np.ndarray, tol: float = 1e-3, timeout: float = 10.0) -> None:
    """Wait until node `name` is within `tol` m of `target`'s position; on timeout say how far and why."""
    try:
        c.wait_for(lambda: np.linalg.norm(c.pose(name)[:3, 3] - target[:3, 3]) < tol, timeout=timeout)
    except ClientError:
        err = np.linalg.norm(c.pose(name)[:3, 3] - target[:3, 3])
        status = [t for t in c.gui_texts() if "solver" in t]
        raise AssertionError(f"{name} still {err * 1e3:.2f} mm from its target after {timeout} s; app: {status}") from None


def _all_finite(c: Client) -> bool:
    return all(np.isfinite(t).all() for t in c.poses().values())


def test_scene_lists_panda_links_and_flange_gizmo(panda_server, robot_model):
    """docs/scene.md: /robots/panda/links/<id> for every link and frame of the file, a gizmo on the
    sensor-constrained frame 8."""
    robot = robot_model("panda")
    with Client.connect(panda_server.url) as c:
        c.wait_for_scene()
        assert c.robots() == ["panda"]
        assert set(c.links("panda")) == {str(i) for i in list(robot.links) + list(robot.frames)}
        assert c.gizmos("panda") == ["8"]
        assert c.node(GIZMO).type == "TransformControlsMessage"


def test_drag_flange_10cm_along_x(panda_server, robot_model, joints_from_poses):
    """Drag the flange gizmo +100 mm along x in 50 steps (orientation held): the published flange pose
    ends within 1 mm of the last target (and keeps its orientation within 0.5 deg), and every joint
    recovered from the published poses stays inside the file's limits at every step."""
    robot = robot_model("panda")
    with Client.connect(panda_server.url) as c:
        c.wait_for_scene()
        _home(c)
        start = settled(c, FLANGE)
        g0 = c.pose(GIZMO)
        assert np.abs(g0 - start).max() < 1e-4  # the released gizmo sits on its link
        path = []
        for i in range(1, 51):
            t = start.copy()
            t[0, 3] += 0.100 * i / 50
            path.append(t)
        worst = []
        c.drag_start(GIZMO)
        try:
            for t in path:
                c.drag_update(GIZMO, t)
                time.sleep(0.01)
                snap = c.poses()
                q = joints_from_poses(robot, snap, ROOT)
                worst.append(min(min(v - robot.links[j].limits[0], robot.links[j].limits[1] - v) for j, v in q.items()))
            _wait_near(c, FLANGE, path[-1])
        finally:
            c.drag_end(GIZMO)
        end = settled(c, FLANGE)
        err = np.linalg.norm(end[:3, 3] - path[-1][:3, 3])
        assert err < 1e-3, f"flange {err * 1e3:.3f} mm from the target"
        cosang = (np.trace(start[:3, :3].T @ end[:3, :3]) - 1) / 2
        assert math.degrees(math.acos(min(1.0, cosang))) < 0.5
        q = joints_from_poses(robot, c.poses(), ROOT)
        for j, v in q.items():
            lo, hi = robot.links[j].limits
            assert lo - 1e-6 <= v <= hi + 1e-6, f"joint {j} = {math.degrees(v):.3f} deg outside [{math.degrees(lo):.1f}, {math.degrees(hi):.1f}]"
        assert min(worst) >= -1e-6, f"a joint left its limits during the drag by {-min(worst)} rad"
        # after the release the gizmo snaps onto the link
        c.wait_for(lambda: np.abs(c.pose(GIZMO) - c.pose(FLANGE)).max() < 1e-4, timeout=3)
        _home(c)


def test_joint_table_matches_published_poses(panda_server, robot_model, joints_from_poses):
    """The GUI joint table (degrees) agrees with the joint values recovered from the published poses."""
    import re

    robot = robot_model("panda")
    with Client.connect(panda_server.url) as c:
        c.wait_for_scene()
        g = c.pose(GIZMO)
        g[2, 3] -= 0.05
        c.drag(GIZMO, [g])
        settled(c, FLANGE)
        time.sleep(0.5)  # the table refreshes at 5 Hz
        q = joints_from_poses(robot, c.poses(), ROOT)
        table = c.wait_for(lambda: next((t for t in c.gui_texts() if "| joint |" in t), None), timeout=5,
                           what="the joint table markdown")
        rows = dict(re.findall(r"^\|\s*(\d+)\s*\|\s*revolute\s*\|\s*(-?[\d.]+) deg", table, flags=re.M))
        assert set(map(int, rows)) == set(q)
        for j, v in q.items():
            assert float(rows[str(j)]) == pytest.approx(math.degrees(v), abs=0.011)
        _home(c)


# --------------------------------------------------------------------------- garbage


def _still_serving(server, moved_by: float = 0.02) -> None:
    """The process is alive, a new client connects and gets the scene, every published pose is finite,
    and the flange still follows a drag (by `moved_by` m along z, within 1 mm)."""
    assert server.alive(), f"server died:\n{server.output}"
    # after a flood the server may still be working through the flooding client's backlog (its
    # callbacks queued, rate-limited, not lost): on a loaded machine that takes seconds, so the
    # connection, the scene and the rest of the flange are waited for, each as long as it takes a
    # slow machine (the waits end as soon as each is there)
    t0 = time.monotonic()
    with Client.connect(server.url, timeout=READY) as c:
        c.wait_for_scene(READY)
        print(f"a new client had the scene {time.monotonic() - t0:.1f} s after the flood")
        _home(c)
        start = settled(c, FLANGE, timeout=READY)
        _home(c)
        start = settled(c, FLANGE)
        assert _all_finite(c)
        target = start.copy()
        target[2, 3] += moved_by
        c.drag(GIZMO, [target])
        _wait_near(c, FLANGE, target)
        assert _all_finite(c)
        _home(c)


def test_nan_and_absurd_poses_are_rejected(panda_server):
    """NaN, inf, 1e30 and a zero quaternion from a client: nothing non-finite is ever published, the
    flange does not jump, and the server keeps working."""
    with Client.connect(panda_server.url) as c:
        c.wait_for_scene()
        _home(c)
        before = settled(c, FLANGE)
        bad = [
            ([float("nan"), 0.0, 0.5], [1.0, 0.0, 0.0, 0.0]),
            ([0.3, float("inf"), 0.5], [1.0, 0.0, 0.0, 0.0]),
            ([1e30, 0.0, 0.5], [1.0, 0.0, 0.0, 0.0]),
            ([0.3, 0.0, 0.5], [0.0, 0.0, 0.0, 0.0]),
            ([0.3, 0.0, 0.5], [float("nan"), 0.0, 0.0, 1.0]),
        ]
        finite = []
        c.add_listener(lambda m: finite.append(all(np.isfinite(m.get(k, [0.0])).all() for k in ("position", "wxyz"))))
        for pos, wxyz in bad:
            c.send({"type": "TransformControlsDragStartMessage", "name": GIZMO, "owner": ""})
            c.send({"type": "TransformControlsUpdateMessage", "name": GIZMO, "wxyz": wxyz, "position": pos, "owner": ""})
            c.send({"type": "TransformControlsDragEndMessage", "name": GIZMO, "owner": ""})
        time.sleep(0.5)
        assert c.connected
        assert all(finite), "a non-finite pose was published"
        assert _all_finite(c)
        after = settled(c, FLANGE)
        assert np.abs(after - before).max() < 1e-4, "a rejected pose moved the flange"
    _still_serving(panda_server)


def test_unknown_message_and_missing_gizmo(panda_server):
    """An unknown message type costs only the sender its connection (viser closes it); messages for a
    gizmo that does not exist, and malformed fields, are ignored; the server keeps serving."""
    with Client.connect(panda_server.url) as c:
        c.wait_for_scene()
        for kind in ("TransformControlsDragStartMessage", "TransformControlsDragEndMessage"):
            c.send({"type": kind, "name": f"{ROOT}/gizmos/999", "owner": ""})
        c.send({"type": "TransformControlsUpdateMessage", "name": "/robots/nobody/gizmos/1",
                "wxyz": [1.0, 0.0, 0.0, 0.0], "position": [0.0, 0.0, 0.0], "owner": ""})
        c.send({"type": "GuiUpdateMessage", "uuid": "no-such-uuid", "updates": {"value": 3.0}})
        time.sleep(0.3)
        assert c.connected
    with Client.connect(panda_server.url) as c:
        c.wait_for_scene()
        c.send({"type": "TransformControlsUpdateMessage", "name": GIZMO, "wxyz": "abcd", "position": [1, 2], "owner": ""})
        c.send({"type": "TransformControlsUpdateMessage", "name": GIZMO, "wxyz": None, "position": None, "owner": ""})
        c.send_bytes(b"\xc1\xff not msgpack")
        time.sleep(0.3)
    with Client.connect(panda_server.url) as c:
        c.wait_for_scene()
        c.send({"type": "NoSuchMessageType", "x": 1})
        with pytest.raises(ClientError):
            c.wait_for(lambda: False, timeout=5)
        assert c.close_code is not None
    _still_serving(panda_server)


def test_burst_of_10000_messages(panda_server):
    """10,000 messages in one burst (drag updates all over the place, some non-finite, slider and button
    updates): the server survives, publishes only finite poses, and still follows a drag."""
    rng = np.random.default_rng(7)
    with Client.connect(panda_server.url) as c:
        c.wait_for_scene()
        finite = []
        c.add_listener(lambda m: finite.append(all(np.isfinite(m.get(k, [0.0])).all() for k in ("position", "wxyz"))))
        slider = c.gui("joint 1").uuid
        c.send({"type": "TransformControlsDragStartMessage", "name": GIZMO, "owner": ""})
        t0 = time.monotonic()
        for i in range(10_000):
            if i % 50 == 49:
                c.send({"type": "GuiUpdateMessage", "uuid": slider, "updates": {"value": float(rng.uniform(-150, 150))}})
                continue
            pos = rng.uniform(-2.0, 2.0, 3)
            q = rng.normal(size=4)
            if i % 97 == 0:
                pos[i % 3] = np.nan
            c.send({"type": "TransformControlsUpdateMessage", "name": GIZMO, "wxyz": q.tolist(), "position": pos.tolist(), "owner": ""})
        c.send({"type": "TransformControlsDragEndMessage", "name": GIZMO, "owner": ""})
        sent = time.monotonic() - t0
        time.sleep(1.0)
        assert c.connected, f"burst connection dropped: {c.close_code} {c.close_reason}"
        assert all(finite) and _all_finite(c)
        print(f"10,000 messages sent in {sent * 1e3:.0f} ms")
    _still_serving(panda_server)
