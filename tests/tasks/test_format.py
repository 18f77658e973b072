"""The task file: round trips, and bad input named by file, waypoint and field."""

from __future__ import annotations

import json

import pytest

from cinegen_app.tasks import TaskError, dump_task, load_task, parse_task, save_task

EXAMPLE = {"format": "cinegen-task/1", "robot": "panda", "speed": 0.5,
           "waypoints": [
               {"name": "start", "joints": {"joint1": 0, "joint2": -45, "joint4": -135}},
               {"name": "above", "move": "joint", "joints": {"joint1": 30, "joint2": -20, "joint4": -120}},
               {"name": "down", "move": "line", "pose": {"link": "7", "xyz": [450, 100, 250], "rpy": [180, 0, 0]}},
               {"name": "grab", "action": "grasp", "object": "box1"},
               {"name": "away", "move": "joint", "joints": {"joint1": -30}, "blend": 20},
               {"name": "rest", "action": "wait", "s": 1.5}]}


def test_the_documented_example_reads_and_round_trips(tmp_path):
    task = parse_task(EXAMPLE, "ex.task.json")
    assert [w.name for w in task.waypoints] == ["start", "above", "down", "grab", "away", "rest"]
    down = task.waypoints[2]
    assert down.move == "line" and down.pose.link == "7" and down.pose.xyz == (450, 100, 250)
    assert down.pose.rpy == (180, 0, 0)
    assert task.waypoints[3].action == "grasp" and task.waypoints[3].object == "box1"
    assert task.waypoints[4].blend == 20 and task.waypoints[5].s == 1.5
    path = tmp_path / "t.task.json"
    path.write_text(dump_task(task))
    again = load_task(path)
    assert json.loads(path.read_text()) == json.loads(dump_task(again))
    assert again.waypoints == task.waypoints and again.speed == task.speed and again.robot == "panda"


def test_save_puts_a_whole_new_file_in_place(tmp_path, monkeypatch):
    """Saving over a task writes a new file and puts it in place (its inode changes: the old one
    was never written in place, so a reader never meets half a file); nothing is left beside it;
    a save that fails keeps the old file whole and leaves nothing beside it."""
    task = parse_task(EXAMPLE, "ex.task.json")
    path = tmp_path / "t.task.json"
    save_task(task, path)
    first = path.stat().st_ino
    save_task(task, path)
    assert path.stat().st_ino != first
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t.task.json"]
    assert load_task(path).waypoints == task.waypoints
    plain = tmp_path / "plain.txt"
    plain.write_text("x")  # the permissions any new file gets here (umask)
    assert path.stat().st_mode == plain.stat().st_mode
    plain.unlink()
    before = path.read_bytes()

    def broken(src, dst):
        raise OSError(28, "No space left on device")

    import os
    monkeypatch.setattr(os, "replace", broken)
    with pytest.raises(OSError, match="No space left"):
        save_task(task, path)
    monkeypatch.undo()
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t.task.json"]


def test_objects_are_read_in_si_and_written_back_in_mm(tmp_path):
    data = dict(EXAMPLE, objects={"box1": {"box": [40, 40, 40], "xyz": [450, 100, 321], "rpy": [0, 0, 90]}})
    task = parse_task(data)
    o = task.objects["box1"]
    assert o["kind"] == "box" and o["size"] == pytest.approx((0.04, 0.04, 0.04))
    assert o["xyz"] == pytest.approx((0.45, 0.1, 0.321)) and o["rpy"][2] == pytest.approx(1.5707963, rel=1e-6)
    assert json.loads(dump_task(task))["objects"] == data["objects"]


@pytest.mark.parametrize("change, expected", [
    (lambda d: d["waypoints"][2]["pose"].update(xyz=[1, 2]), "waypoint 3 'down': pose.xyz must be a list of 3"),
    (lambda d: d["waypoints"][1].update(move="curve"), "waypoint 2 'above': move must be one of joint, line"),
    (lambda d: d["waypoints"][3].pop("object"), "waypoint 4 'grab': grasp needs 'object'"),
    (lambda d: d["waypoints"][4].update(blend=-1), "waypoint 5 'away': blend must be >= 0 mm"),
    (lambda d: d["waypoints"][0]["joints"].update(joint1="x"), "waypoint 1 'start': joints.joint1 must be a finite"),
    (lambda d: d["waypoints"][1].update(speed=1.5), "waypoint 2 'above': speed must be in (0, 1]"),
    (lambda d: d["waypoints"][1].update(name="start"), "waypoint 2 'start': the name is already waypoint 1"),
    (lambda d: d["waypoints"][3].update(move="line"), "waypoint 4 'grab': an action waypoint has no 'move'"),
    (lambda d: d.update(format="cinegen-task/2"), "format must be 'cinegen-task/1'"),
    (lambda d: d["waypoints"][1].update(colour="red"), "waypoint 2 'above': unknown field 'colour'"),
])
def test_bad_input_names_the_waypoint_and_field(change, expected):
    data = json.loads(json.dumps(EXAMPLE))
    change(data)
    with pytest.raises(TaskError) as err:
        parse_task(data, "t.task.json")
    assert expected in str(err.value) and str(err.value).startswith("t.task.json")


def test_bad_json_names_line_and_column(tmp_path):
    path = tmp_path / "bad.task.json"
    path.write_text('{"format": "cinegen-task/1",\n "waypoints": [,]}')
    with pytest.raises(TaskError, match=r"bad.task.json:2:16: invalid JSON"):
        load_task(path)
