"""make_driver / make_link from `cinegen serve` style flags; the sim driver running on its own thread."""

from __future__ import annotations

import argparse

import numpy as np
import pytest
from polling import wait_until
from robot_helpers import check_stream, panda

from cinegen_app.robot.drivers.sim import SimDriver
from cinegen_app.robot.drivers.zenoh_driver import ZenohDriver
from cinegen_app.robot.factory import add_driver_arguments, make_driver, make_link
from cinegen_app.robot.link import LINK_OK


def parse(*argv):
    p = argparse.ArgumentParser()
    add_driver_arguments(p)
    return p.parse_args(list(argv))


def test_flags_build_the_named_driver():
    _, _, limits = panda()
    assert make_driver(parse(), "panda", limits) is None
    sim = make_driver(parse("--driver", "sim", "--latency", "0.3", "--command-rate", "50"), "panda", limits)
    assert isinstance(sim, SimDriver) and sim.latency == 0.3 and sim.rate == 50
    z = make_driver(parse("--driver", "zenoh", "--zenoh-connect", "tcp/127.0.0.1:7447", "tcp/127.0.0.1:7448",
                          "--zenoh-format", "ros2"), "panda", limits)
    assert isinstance(z, ZenohDriver) and z.connect == ["tcp/127.0.0.1:7447", "tcp/127.0.0.1:7448"]
    assert z.format == "ros2" and not z.scouting
    with pytest.raises(SystemExit):
        parse("--driver", "serial")


def test_sim_link_on_threads_reaches_target_within_limits():
    _, kin, limits = panda()
    q0 = kin.home()
    link = make_link(parse("--driver", "sim", "--latency", "0.05"), "panda", limits, initial=q0)
    sent = []
    orig = link.driver.send
    link.driver.send = lambda t, n, p, v: (sent.append((t, np.array(p), np.array(v))), orig(t, n, p, v))
    link.start()
    try:
        wait_until(lambda: link.link == LINK_OK, timeout=10, what="sim connected")
        target = q0 + np.radians(5.0)
        link.set_target(target)
        assert link.enable()
        wait_until(lambda: np.abs(link.driver.measured().position - target).max() < 1e-3, timeout=20,
                   what="sim robot at the target")
    finally:
        link.stop_and_close()
    assert check_stream(sent, limits) > 20
    assert not sent[-1][2].any()  # closed at standstill


def test_joint_limits_read_the_model_and_default_where_missing():
    import math

    from cinegen_app.model import Link, Robot
    from cinegen_app.kinematics import Kinematics
    from cinegen_app.robot.limits import joint_limits
    robot = Robot(name="r", links={
        1: Link(id=1, pred=0, limits=(-1.0, 1.0), velocity=2.0, acceleration=5.0, name="shoulder"),
        2: Link(id=2, pred=1, joint="prismatic", limits=(0.0, 0.3), actuated=True),
        3: Link(id=3, pred=2, joint="fixed")})
    kin = Kinematics(robot)
    lim = joint_limits(robot, kin)
    assert lim.names == ["shoulder", "joint2"]
    np.testing.assert_allclose(lim.vmax, [2.0, 0.1])  # joint2: the prismatic default 100 mm/s
    np.testing.assert_allclose(lim.amax, [5.0, 0.3])
    np.testing.assert_allclose(lim.lower, [-1.0, 0.0])
    np.testing.assert_allclose(lim.to_gui([math.pi, 0.25]), [180.0, 250.0])
    sub = joint_limits(robot, kin, joints=kin.actuated)
    assert sub.names == ["joint2"] and sub.index.tolist() == [1]
