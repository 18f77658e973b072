"""End to end: `cinegen fake-device spaceball` on a pty drives `cinegen serve robots/rv-m1-spaceball.raff`.

The whole path from a serial device to the robot, each part a real process: the fake device (its own pty and a
symlink we control), the server (a subprocess through `cinegen_app.testing.ServerProcess`), the
headless client (the browser's protocol). Unplug = stop the fake device (the pty master closes and its
link goes away); replug = a new fake device on the same link.

Truths:
- docs/serial-devices-protocol.md and docs/devices.md: the fake device answers the init as a Spaceball 4000
  FLX and its scripted motion is not zero (smooth pushes along x and y, twists about z and y, several
  thousand counts, so tens of mm at the default gains), so the flange must move;
- the RAFF file's joint limits (degrees in the file), joint values recovered from the published link
  poses with the Khalil-Kleinfinger transform of tests/e2e/conftest.py (not cinegen's kinematics);
- docs/scene.md: labels `constraint 6` (`sensor 2 (spaceball)` / `gizmo`), the device status text
  `**sensor 2** spaceball on <port>: **ok|disconnected** · model ...`, gizmo `/robots/rv_m1/gizmos/6`,
  and "grabbing the gizmo of a node on a serial sensor switches that constraint to gizmo";
- docs/devices.md: a read error sets "disconnected" and the sensor reopens the port by itself
  when the path exists again (back-off at most 2 s).
"""

from __future__ import annotations

import math
import re
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from e2e_helpers import settled

from cinegen_app import load_raff
from cinegen_app.client import Client, ClientError
from cinegen_app.library import robots_dir
from cinegen_app.testing import ServerProcess

pytestmark = pytest.mark.e2e

REPO = Path(__file__).resolve().parents[2]
SOURCE = robots_dir() / "rv-m1-spaceball.raff"
ROOT = "/robots/rv_m1"
FLANGE = f"{ROOT}/links/6"
GIZMO = f"{ROOT}/gizmos/6"
SERIAL_CHOICE = "sensor 2 (spaceball)"


class FakeDevice:
    """`cinegen fake-device spaceball --link LINK` as a subprocess; first stdout line = pty path."""

    def __init__(self, link: Path):
        self.link = link
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "cinegen_app.cli", "fake-device", "spaceball", "--link", str(link)],
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=REPO)
        self.path = self.proc.stdout.readline().strip()
        if not self.path.startswith("/dev/"):
            rest = self.proc.communicate(timeout=5)[0] if self.proc.poll() is not None else ""
            self.stop()
            raise AssertionError(f"fake-device printed {self.path!r} instead of a pty path\n{rest}")
        assert link.is_symlink() and Path(link.resolve()) == Path(self.path).resolve()

    def stop(self) -> None:
        """SIGTERM (the device removes its link, closes the pty master), then wait; kill if stuck."""
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5)
        if self.proc.stdout is not None:
            self.proc.stdout.close()


def _device_text(c: Client) -> str:
    texts = [t for t in c.gui_texts() if "**sensor 2**" in t]
    return texts[0] if texts else ""


def _status(c: Client) -> str | None:
    m = re.search(r"\*\*sensor 2\*\* spaceball on `[^`]*`: \*\*(\w+)\*\*", _device_text(c))
    return m.group(1) if m else None


def _wait_status(c: Client, want: str, timeout: float) -> str:
    try:
        c.wait_for(lambda: _status(c) == want, timeout=timeout)
    except ClientError:
        raise AssertionError(f"device status not {want!r} after {timeout} s: {_device_text(c)!r}") from None
    return _device_text(c)


def _check_state(c: Client, robot, limits: dict, joints_from_poses) -> None:
    """Every published pose finite; every joint inside the file's limits (1e-6 rad slack)."""
    poses = c.poses()
    assert all(np.isfinite(T).all() for T in poses.values()), "non-finite pose published"
    q = joints_from_poses(robot, poses, ROOT)
    for jid, (lo, hi) in limits.items():
        assert lo - 1e-6 <= q[jid] <= hi + 1e-6, \
            f"joint {jid} = {math.degrees(q[jid]):.3f} deg outside [{math.degrees(lo):.1f}, {math.degrees(hi):.1f}]"


def _watch_motion(c: Client, robot, limits, joints_from_poses, min_move: float, timeout: float) -> float:
    """Sample the flange every 50 ms (checking limits and finiteness each time) until it has moved
    `min_move` m from where it was at the start of the watch; return the distance."""
    p0 = c.pose(FLANGE)[:3, 3]
    deadline = time.monotonic() + timeout
    best = 0.0
    while time.monotonic() < deadline:
        _check_state(c, robot, limits, joints_from_poses)
        best = max(best, float(np.linalg.norm(c.pose(FLANGE)[:3, 3] - p0)))
        if best >= min_move:
            return best
        time.sleep(0.05)
    raise AssertionError(f"flange moved only {best * 1e3:.1f} mm in {timeout} s under the fake Spaceball; "
                         f"device: {_device_text(c)!r}")


def test_fake_spaceball_moves_rv_m1_unplug_and_replug(tmp_path, joints_from_poses):
    """Truth: module docstring (the fake device's non-zero scripted motion and Spaceball 4000 FLX
    replies; the RAFF file's joint limits; docs/scene.md labels and status text; docs/devices.md
    disconnect / reconnect)."""
    link = tmp_path / "sb"
    text = SOURCE.read_text()
    assert text.count('port "/tmp/cinegen-spaceball"') == 1
    raff = tmp_path / "rv-m1-spaceball.raff"
    raff.write_text(text.replace('port "/tmp/cinegen-spaceball"', f'port "{link}"'))
    doc = load_raff(raff)
    assert not doc.warnings, doc.warnings  # no graphics file left unresolved by the move to tmp_path
    assert doc.sensors[2].port == str(link) and doc.sensors[2].device == "spaceball"
    robot = next(iter(doc.robots.values()))
    limits = {jid: l.limits for jid, l in robot.links.items() if l.joint != "fixed"}
    assert len(limits) == 5 and all(lim is not None for lim in limits.values())

    fake = FakeDevice(link)
    try:
        with ServerProcess([raff], cwd=REPO) as srv, Client.connect(srv.url) as c:
            c.wait_for_scene()
            assert c.robots() == ["rv_m1"]
            assert c.gizmos("rv_m1") == ["6"]
            # the flange starts on the Spaceball: it is the constraint's first non-zero sensor
            assert c.gui_value("constraint 6") == SERIAL_CHOICE

            # plugged in: status ok, the model identified from the init replies, the arm moves
            ok = _wait_status(c, "ok", timeout=8.0)
            assert "model Spaceball 4000 FLX" in ok, ok
            assert f"`{link}`" in ok, ok
            moved = _watch_motion(c, robot, limits, joints_from_poses, min_move=0.015, timeout=8.0)
            assert moved >= 0.015

            # unplug: "disconnected", the server lives on, the gizmo still drives the flange
            fake.stop()
            assert not link.exists()
            gone = _wait_status(c, "disconnected", timeout=5.0)
            assert "last error" in gone, gone
            assert srv.alive()
            c.press("Reset to home")  # a known reachable start for the drag (home is inside all limits)
            home = {jid: robot.links[jid].theta for jid in limits}  # the file's theta values (rad)

            def at_home() -> bool:
                q = joints_from_poses(robot, c.poses(), ROOT)
                return max(abs(q[j] - home[j]) for j in home) < 1e-3

            c.wait_for(at_home, timeout=5.0)
            start = c.pose(FLANGE)
            goal = start.copy()
            goal[:3, 3] += [0.0, 0.0, 0.03]  # 30 mm up, same orientation: in the arm's plane
            steps = [start.copy() for _ in range(10)]
            for k, T in enumerate(steps, 1):
                T[:3, 3] = start[:3, 3] + (goal[:3, 3] - start[:3, 3]) * k / len(steps)
            c.drag(GIZMO, steps, interval=0.02)
            try:
                c.wait_for(lambda: np.linalg.norm(c.pose(FLANGE)[:3, 3] - goal[:3, 3]) < 1e-3, timeout=5.0)
            except ClientError:
                err = np.linalg.norm(c.pose(FLANGE)[:3, 3] - goal[:3, 3])
                raise AssertionError(f"gizmo drag with the device unplugged: flange {err * 1e3:.2f} mm "
                                     "from the goal") from None
            _check_state(c, robot, limits, joints_from_poses)
            assert c.gui_value("constraint 6") == "gizmo"  # grabbing the gizmo took it over
            # back onto the (still unplugged) device: no readings, so the flange is held where the
            # drag left it (once the solver has finished converging onto the goal: the last mm takes
            # longer on a loaded machine)
            held = settled(c, FLANGE, quiet=0.3, timeout=10.0)
            c.set_value("constraint 6", SERIAL_CHOICE)
            time.sleep(0.3)
            assert np.linalg.norm(c.pose(FLANGE)[:3, 3] - held[:3, 3]) < 1e-4

            # replug on the same path: the sensor reconnects by itself, the motion resumes
            fake = FakeDevice(link)
            back = _wait_status(c, "ok", timeout=8.0)
            assert "model Spaceball 4000 FLX" in back, back
            moved = _watch_motion(c, robot, limits, joints_from_poses, min_move=0.015, timeout=8.0)
            assert moved >= 0.015
            assert srv.alive()
    finally:
        fake.stop()
