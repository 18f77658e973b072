"""Shared test helpers: the Panda's joint limits, and a checker of a recorded command stream."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from cinegen_app.kinematics import Kinematics
from cinegen_app.raff.parser import load_raff
from cinegen_app.robot.limits import joint_limits

PANDA = Path(__file__).resolve().parents[2] / "robots" / "panda.raff"


def panda():
    """(robot, kinematics, JointLimits) of robots/panda.raff."""
    doc = load_raff(PANDA)
    robot = doc.robots["panda"]
    kin = Kinematics(robot)
    return robot, kin, joint_limits(robot, kin)


def check_stream(commands, limits, rel=1e-6):
    """Every consecutive pair (stamp, position, velocity) obeys the velocity, acceleration and
    position limits measured against the stamps; returns the number of pairs checked."""
    pairs = 0
    for (t0, p0, v0), (t1, p1, v1) in zip(commands, commands[1:]):
        dt = t1 - t0
        assert dt > 0
        assert np.all(np.abs(v1) <= limits.vmax * (1 + rel)), f"velocity {v1} over {limits.vmax}"
        assert np.all(np.abs(p1 - p0) <= limits.vmax * dt * (1 + rel) + 1e-12), "position step over vmax*dt"
        assert np.all(np.abs(v1 - v0) <= limits.amax * dt * (1 + rel) + 1e-12), "velocity step over amax*dt"
        assert np.all(p1 >= limits.lower - 1e-12) and np.all(p1 <= limits.upper + 1e-12)
        pairs += 1
    return pairs


#: The step of a `LinkRig`, s (the link's command rate and the sim's tick: 100 Hz).
RIG_DT = 0.01


class LinkRig:
    """A Panda's robot link and a sim driver (latency, jitter, loss) sharing a fake clock;
    `run(seconds)` advances both at 100 Hz. Every command sent is in `sent` (stamp, position,
    velocity), every link event in `events` (time, kind), every connect in `connected`."""

    def __init__(self, latency=0.1, jitter=0.0, loss=0.0, seed=5, initial=None, **link_kw):
        from fake_clock import FakeClock

        from cinegen_app.robot.drivers.sim import SimDriver
        from cinegen_app.robot.link import RobotLink

        _, kin, self.limits = panda()
        self.q0 = kin.home() if initial is None else initial
        self.clock = FakeClock(1000.0)
        self.driver = SimDriver(self.limits, latency=latency, initial=self.q0, clock=self.clock, thread=False,
                                jitter=jitter, loss=loss, seed=seed)
        self.sent = []
        original = self.driver.send

        def record(stamp, names, position, velocity):
            self.sent.append((stamp, np.array(position), np.array(velocity)))
            original(stamp, names, position, velocity)

        self.driver.send = record
        self.events = []
        self.connected = []
        self.link = RobotLink(self.driver, self.limits, command_rate=100, clock=self.clock,
                              on_event=lambda k, d: self.events.append((self.t, k)),
                              on_connect=self.connected.append, **link_kw)
        self.driver.start()

    @property
    def t(self):
        return self.clock.t

    def run(self, seconds):
        for _ in range(int(round(seconds / RIG_DT))):
            self.clock.advance(RIG_DT)
            self.driver.advance(self.t)
            self.link.tick(self.t)

    def kinds(self):
        return [k for _, k in self.events]

    def measured(self):
        return self.driver.measured().position
