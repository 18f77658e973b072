"""Every `examples/*.py` runs as a user runs it and prints what it computed, checked here.

Each example is a subprocess of this Python (the venv's), from the repository root, with this
checkout first on PYTHONPATH and TMPDIR in the test's own folder. It must exit 0. The examples
are found by glob, so a new one is run too; the ones listed in CHECKS have their printed figures
checked against an independent truth: Craig's modified-DH product of the Panda's published table
(tests/truth.py), the closed-form Delta, a second MCAP reader, the robot file's box geometry.
The timeout only bounds a machine that is still compiling the numba kernels.
"""

from __future__ import annotations

import json
import math
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import truth

pytestmark = pytest.mark.e2e  # subprocesses; 02 starts `cinegen serve` (scheduled with those)

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = sorted((ROOT / "examples").glob("*.py"))
TIMEOUT_S = 1200.0  # readiness bound: a cold kernel cache compiles for minutes on two cores

# ------------------------------------------------------------------ independent references
# Franka's modified-DH table (a, d, alpha) and the hand, as the Franka Control Interface
# documentation gives them (cited in robots/panda.raff's header); flange d = 0.107 m, the
# Franka Hand TCP 0.1034 m beyond it, rotated -45 deg about its z.
PANDA_MDH = [(0.0, 0.333, 0.0), (0.0, 0.0, -math.pi / 2), (0.0, 0.316, math.pi / 2),
             (0.0825, 0.0, math.pi / 2), (-0.0825, 0.384, -math.pi / 2), (0.0, 0.0, math.pi / 2),
             (0.088, 0.0, math.pi / 2)]
PANDA_HOME_DEG = [0.0, -45.0, 0.0, -135.0, 0.0, 90.0, 45.0]  # the "ready" pose (libfranka)


def panda_flange(q) -> np.ndarray:
    T = np.eye(4)
    for (a, d, alpha), qi in zip(PANDA_MDH, q):
        T = T @ truth.craig_mdh(a, alpha, d, qi)
    return T @ truth.craig_mdh(0.0, 0.0, 0.107, 0.0)


def panda_hand(q) -> np.ndarray:
    return panda_flange(q) @ truth.rz(-math.pi / 4) @ truth.trans(z=0.1034)


def numbers(output: str, label: str) -> np.ndarray:
    """The bracketed list printed after `label` (first occurrence)."""
    m = re.search(re.escape(label) + r"[^\[]*\[([^\]]*)\]", output)
    assert m, f"no {label!r} line in:\n{output}"
    return np.array([float(v) for v in m.group(1).split(",")])


def rotation_angle(R) -> float:
    return math.acos(max(-1.0, min(1.0, (np.trace(R) - 1.0) / 2.0)))


# ------------------------------------------------------------------ per-example checks
def check_load_and_solve(out: str, tmp: Path) -> None:
    goal = np.radians(numbers(out, "goal joints (deg):"))
    solved = np.radians(numbers(out, "solved joints (deg):"))
    target = panda_hand(goal)
    np.testing.assert_allclose(numbers(out, "FK: hand at xyz") / 1000.0, target[:3, 3], atol=2e-6)
    reached = panda_hand(solved)  # the solution, by the published table: the hand on the target
    assert np.linalg.norm(reached[:3, 3] - target[:3, 3]) < 1e-6
    assert rotation_angle(target[:3, :3].T @ reached[:3, :3]) < 1e-5
    m = re.search(r"check: position error (\S+) mm, rotation error (\S+) deg", out)
    assert m and float(m.group(1)) < 1e-3 and float(m.group(2)) < 1e-3
    assert "converged" in out


def check_drive_a_running_app(out: str, tmp: Path) -> None:
    world = numbers(out, "link 8 at") / 1000.0
    base = numbers(out, "in the world,") / 1000.0  # the app starts at home: the published table's flange
    np.testing.assert_allclose(base, panda_flange(np.radians(PANDA_HOME_DEG))[:3, 3], atol=2e-6)
    np.testing.assert_allclose(world, base + numbers(out, "(placement") / 1000.0, atol=2e-6)
    dragged = numbers(out, "dragged the gizmo by") / 1000.0
    moved = numbers(out, "moved by") / 1000.0
    np.testing.assert_allclose(moved, dragged, atol=2e-5)  # the wait's 10 um and the rounding
    assert np.linalg.norm(dragged) > 0.04
    assert float(re.search(r"turned by (\S+) deg", out).group(1)) < 0.01  # orientation held
    assert "exit status 0" in out


def check_record_and_read_back(out: str, tmp: Path) -> None:
    from mcap.reader import make_reader  # a second reader: the file's own summary and index

    path = Path(re.search(r"recorded (\S+\.mcap)", out).group(1))
    assert tmp in path.parents  # the example's temporary folder is this test's
    counts: dict[str, int] = {}
    last_q = None
    with open(path, "rb") as f:
        for _, channel, message in make_reader(f).iter_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            if channel.topic == "/minidelta/joints/commanded":
                last_q = json.loads(message.data)
    printed = {t: int(n) for t, n in re.findall(r"^\s+(/\S+): (\d+) messages$", out, re.M)}
    assert printed == counts
    assert counts["/minidelta/joints/commanded"] > 0
    assert int(re.search(r"total: (\d+) messages", out).group(1)) == sum(counts.values())
    # the last commanded motors through the closed-form Delta (the file's cited geometry)
    q = dict(zip(last_q["name"], last_q["position"]))
    motors = [q["joint1"], q["joint11"], q["joint21"]]
    platform = truth.delta_fk(motors, 0.132011139050208, 0.0331976404784035, 0.112, 0.232,
                              [math.radians(a) for a in (-90, 30, 150)])
    np.testing.assert_allclose(numbers(out, "platform at the last sample:") / 1000.0, platform, atol=1e-6)


def check_stream_to_the_simulated_robot(out: str, tmp: Path) -> None:
    move = numbers(out, "commanded move (deg):")
    target = numbers(out, "target joints (deg):")
    np.testing.assert_allclose(target, np.array(PANDA_HOME_DEG) + move, atol=1e-4)
    np.testing.assert_allclose(numbers(out, "measured joints (deg):"), target, atol=1e-3)
    assert float(re.search(r"peak measured speed: (\S+) of", out).group(1)) <= 1.0 + 1e-9
    m = re.search(r"commands sent (\d+), last ack (\d+), round trip median (\S+) ms", out)
    assert m and 0 < int(m.group(2)) <= int(m.group(1))
    assert float(m.group(3)) >= 100.0  # 50 ms each way: no round trip is shorter
    events = re.search(r"^events: (.*)$", out, re.M).group(1).split(", ")
    assert events[:2] == ["connected", "enabled"] and events[-1] == "stopped", events


def check_a_task(out: str, tmp: Path) -> None:
    first, second = out.split("with 'down' at z = ")
    assert ": 8 segments" in first and ", feasible" in first
    clear = [float(v) for v in re.findall(r"clearance (-?[\d.]+) mm", first)]
    assert clear and min(clear) >= 0.0
    assert all(float(v) <= 100.0 for v in re.findall(r"limits (\d+)%", first))
    # the lowered waypoint: (450, 100, 291) mm is inside the table box of robots/panda-table.raff
    # (300 x 400 x 300 mm centred at (450, 0, 150)): the check must name a collision there
    z = float(second.split(" mm")[0])
    tcp = np.array([450.0, 100.0, z])
    assert np.all(np.abs(tcp - [450.0, 0.0, 150.0]) < np.array([300.0, 400.0, 300.0]) / 2)
    assert "INFEASIBLE" in second
    assert re.search(r"problem: waypoint 3 'down': collision: collision with obstacle 1", second)
    assert re.search(r"segment 3 'down' \(line\):.*clearance -[\d.]+ mm.*collision", second)


CHECKS = {
    "01_load_and_solve.py": check_load_and_solve,
    "02_drive_a_running_app.py": check_drive_a_running_app,
    "03_record_and_read_back.py": check_record_and_read_back,
    "04_stream_to_the_simulated_robot.py": check_stream_to_the_simulated_robot,
    "05_a_task.py": check_a_task,
}


def run_example(path: Path, tmp: Path) -> subprocess.CompletedProcess:
    env = dict(os.environ, TMPDIR=str(tmp), PYTHONUNBUFFERED="1",
               PYTHONPATH=os.pathsep.join([str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])]))
    return subprocess.run([sys.executable, str(path)], cwd=ROOT, env=env, capture_output=True, text=True,
                          timeout=TIMEOUT_S)


def test_examples_are_found():
    assert len(EXAMPLES) >= 5
    assert set(CHECKS) <= {p.name for p in EXAMPLES}  # a check for a renamed example fails here


@pytest.mark.parametrize("path", EXAMPLES, ids=lambda p: p.name)
def test_example_runs_and_prints_what_it_computed(path: Path, tmp_path: Path):
    proc = run_example(path, tmp_path)
    assert proc.returncode == 0, f"{path.name} exited {proc.returncode}:\n{proc.stdout}\n{proc.stderr}"
    assert proc.stdout.strip(), f"{path.name} printed nothing"
    check = CHECKS.get(path.name)
    if check is not None:
        check(proc.stdout, tmp_path)


@pytest.mark.parametrize("path", EXAMPLES, ids=lambda p: p.name)
def test_example_says_what_it_shows_and_how_to_run_it(path: Path):
    import ast

    doc = ast.get_docstring(ast.parse(path.read_text()))
    assert doc and len(doc.splitlines()) >= 3, f"{path.name}: no docstring saying what it shows"
    assert f".venv/bin/python examples/{path.name}" in doc, f"{path.name}: the docstring does not say how to run it"
    assert f"(examples/{path.name})" in (ROOT / "README.md").read_text(), f"README.md does not link {path.name}"
