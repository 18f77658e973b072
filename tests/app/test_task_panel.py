"""The Task folder in process (panda-table, sim driver), driven through the headless client by
its GUI labels: load, Check (infeasible waypoints red with the reason), Preview, Execute through
the robot link, editing, Save task.

Truths: the task file's poses and joints (forward kinematics of the commanded robot), the link's
own command, the saved file read back."""

from __future__ import annotations

import copy
import json

import numpy as np
import pytest

import polling
from scene_sessions import linked_session
from task_helpers import FIVE, ROBOTS

from cinegen_app import load_raff
from cinegen_app.kinematics import Kinematics
from cinegen_app.robot import joint_limits
from cinegen_app.record.reader import open_recording
from cinegen_app.tasks import load_task

TABLE = ROBOTS / "panda-table.raff"


@pytest.fixture(scope="module")
def session():
    robot = load_raff(TABLE).robots["panda"]
    names = joint_limits(robot, Kinematics(robot)).names
    start = np.radians([FIVE["waypoints"][0]["joints"][n] for n in names])
    sessions = linked_session(TABLE, "panda", start, rate=200)
    s = next(sessions)
    try:
        polling.wait_until(lambda: s[2].link == "ok", 10, "link ok")
        yield s
    finally:
        sessions.close()


def listing(app) -> str:
    return app.panels.task.listing.content


def load(client, app, tmp_path, data, name="t.task.json"):
    f = tmp_path / name
    f.write_text(json.dumps(data))
    client.set_value("Task file", str(f))
    polling.wait_until(lambda: app.panels.task.file.value == str(f), 5, "file name")
    client.press("Load task")
    polling.wait_until(lambda: len(app.panels.task.task.waypoints) == len(data["waypoints"])
                       and app.panels.task.task.source == str(f), 5, "task loaded")
    # and listed: the panel then sets the Waypoint dropdown, which would undo a selection sent earlier
    names = [w["name"] for w in data["waypoints"]]
    select = app.panels.task.select
    polling.wait_until(lambda: list(select.options) == names and select.value in names, 5, "waypoints listed")


def test_check_shows_an_infeasible_waypoint_red_with_its_reason(session, tmp_path):
    app, r, link, client = session
    bad = copy.deepcopy(FIVE)
    bad["waypoints"][2].update(name="inside", pose={"link": "9", "xyz": [450, 0, 250], "rpy": [180, 0, 0]})
    load(client, app, tmp_path, bad, "bad.task.json")
    client.press("Check")
    polling.wait_until(lambda: "checked" in app.panels.task.message, 30, "checked")
    text = listing(app)
    assert "color:red" in text and "**inside**" in text and "collision with obstacle 1" in text
    red = [line for line in text.split("\n\n") if "color:red" in line]
    assert "inside" in red[0] and not any("start" in line or "above" in line for line in red)
    assert app.panels.task._path_handle is not None  # the tool path is drawn
    link.enable(True)
    client.press("Execute")  # refused: nothing moves
    polling.wait_until(lambda: "not executed" in app.panels.task.message, 10, "refused")
    assert app.panels.task.runner is None
    link.enable(False)


def test_preview_then_execute_reach_the_waypoints(session, tmp_path):
    app, r, link, client = session
    panel = app.panels.task
    load(client, app, tmp_path, FIVE)
    q_before = r.engine.q.copy()
    client.press("Preview")
    polling.wait_until(lambda: panel.playing, 10, "preview started")
    seen = []
    polling.wait_until(lambda: seen.append(r.engine.q.copy()) or not panel.playing, 60, "preview done")
    assert max(np.abs(q - q_before).max() for q in seen) > 0.3  # the commanded robot moved
    assert np.allclose(r.engine.q, q_before, atol=1e-6)  # and came back
    assert link.shaper.at_rest and not link.enabled  # the robot did not move
    assert link.enable(True)
    app.recording.directory = tmp_path  # the execution is recorded: /panda/task
    app.start_recording()
    client.press("Execute")
    polling.wait_until(lambda: panel.runner is not None, 30, "executing")
    polling.wait_until(lambda: panel.runner is None, 60, "executed")
    assert "task done" in panel.message
    # the last waypoint's joints, on the command and on the commanded robot
    tr = panel.task_robot()[1]
    end = FIVE["waypoints"][4]["joints"]
    for name, value in end.items():
        c = tr.by_name[name]
        assert abs(np.degrees(link.shaper.position[c]) - value) < 0.1
    # the commanded robot holds the last waypoint's pose (its gizmo target re-snapped there;
    # a redundant arm may still move in its null space)
    assert np.linalg.norm(tr.pose(r.engine.q, 8)[:3, 3] - tr.pose(link.shaper.position, 8)[:3, 3]) < 1e-3
    path = app.recording_panel.stop()
    task_channel = open_recording(path).task("panda")
    kinds = [m["kind"] for _, m in task_channel]
    assert kinds[0] == "task" and kinds[-1] == "task done", kinds
    recorded = task_channel[0][1]["task"]
    assert [w["name"] for w in recorded["waypoints"]] == [w["name"] for w in FIVE["waypoints"]]
    segments = [m["detail"]["detail"] for _, m in task_channel if m["kind"] == "segment"]
    moves = [w["name"] for w in FIVE["waypoints"][1:] if "action" not in w]
    assert [d.split()[1] for d in segments] == moves
    actions = [(m["kind"], m["detail"]["detail"]) for _, m in task_channel if m["kind"] not in ("task", "segment")]
    grasp = [w for w in FIVE["waypoints"] if w.get("action") == "grasp"][0]
    assert ("grasp", f"{grasp['name']} {grasp['object']}") in actions, actions
    stamps = [t for t, _ in task_channel]
    assert stamps == sorted(stamps)
    link.enable(False)


def test_edit_and_save(session, tmp_path):
    app, r, link, client = session
    panel = app.panels.task
    load(client, app, tmp_path, FIVE)
    client.set_value("Waypoint", "above")
    polling.wait_until(lambda: panel.select.value == "above", 5, "selected")
    client.press("Duplicate")
    polling.wait_until(lambda: len(panel.task.waypoints) == 6, 5, "duplicated")
    assert [w.name for w in panel.task.waypoints][:3] == ["start", "above", "above 2"]
    client.press("Delete")
    polling.wait_until(lambda: len(panel.task.waypoints) == 5, 5, "deleted")
    client.press("Add waypoint")
    polling.wait_until(lambda: len(panel.task.waypoints) == 6, 5, "added")
    added = next(w for w in panel.task.waypoints if w.name.startswith("wp"))
    assert panel.task.waypoints.index(added) == panel.task.waypoints.index(panel.task.waypoints[-1])  # after "away"
    q = r.engine.q
    assert added.joints["joint1"] == pytest.approx(np.degrees(q[0]), abs=1e-4)
    client.press("Up")
    polling.wait_until(lambda: panel.task.waypoints[-2] is added, 5, "moved up")
    out = tmp_path / "saved.task.json"
    client.set_value("Task file", str(out))
    polling.wait_until(lambda: panel.file.value == str(out), 5, "file name")
    client.press("Save task")
    polling.wait_until(out.exists, 5, "saved")
    again = load_task(out)
    assert [w.name for w in again.waypoints] == [w.name for w in panel.task.waypoints]
    assert again.objects == panel.task.objects
