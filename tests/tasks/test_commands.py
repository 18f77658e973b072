"""`cinegen task check|export` as the command line runs them: exit codes, the table, named problems."""

from __future__ import annotations

import copy
import json

from task_helpers import FIVE, PICK, ROBOTS

from cinegen_app.cli import main


def test_check_prints_each_segment_side_by_side_and_exits_0(capsys):
    rc = main(["task", "check", str(ROBOTS / "panda-table.raff"), str(PICK), str(ROBOTS / "panda.raff")])
    out = capsys.readouterr().out
    assert rc == 0, out
    assert "panda-table.raff (panda)" in out and "panda.raff (panda)" in out
    for name in ("above", "down", "lift", "over", "put", "up", "home"):
        assert f" {name} " in out
    assert "cycle time" in out and out.count(": feasible") == 2


def test_check_names_a_waypoint_inside_the_obstacle_and_exits_1(tmp_path, capsys):
    data = copy.deepcopy(FIVE)
    data["waypoints"][2].update(name="inside", pose={"link": "9", "xyz": [450, 0, 250], "rpy": [180, 0, 0]})
    f = tmp_path / "bad.task.json"
    f.write_text(json.dumps(data))
    rc = main(["task", "check", str(ROBOTS / "panda-table.raff"), str(f)])
    out = capsys.readouterr().out
    assert rc == 1
    assert "waypoint 3 'inside': collision: collision with obstacle 1" in out


def test_check_names_a_line_through_a_singularity_and_exits_1(tmp_path, capsys):
    f = tmp_path / "sing.task.json"
    f.write_text(json.dumps({"format": "cinegen-task/1", "speed": 0.5, "waypoints": [
        {"name": "a", "joints": {"joint1": 0, "joint2": -45, "joint3": -45, "joint4": 0, "joint5": 30, "joint6": 0}},
        {"name": "flip", "move": "line", "joints": {"joint5": -30}}]}))
    rc = main(["task", "check", str(ROBOTS / "puma560.raff"), str(f)])
    out = capsys.readouterr().out
    assert rc == 1 and "waypoint 2 'flip': singular" in out


def test_bad_task_file_is_exit_2_with_the_place(tmp_path, capsys):
    f = tmp_path / "t.task.json"
    f.write_text('{"format": "cinegen-task/1", "waypoints": [{"name": "a", "joints": {"joint9": 1}}]}')
    rc = main(["task", "check", str(ROBOTS / "panda.raff"), str(f)])
    err = capsys.readouterr().err
    assert rc == 2 and "waypoint 1 'a': joints.joint9: robot 'panda' has no joint 'joint9'" in err


def test_export_json(tmp_path, capsys):
    out = tmp_path / "t.json"
    assert main(["task", "export", str(ROBOTS / "panda-table.raff"), str(PICK), "-o", str(out)]) == 0
    data = json.loads(out.read_text())
    assert data["joints"][0] == "joint1" and data["rate"] == 100.0
    assert len(data["time"]) == len(data["position"]) == len(data["velocity"])
    assert abs(data["time"][1] - 0.01) < 1e-12
