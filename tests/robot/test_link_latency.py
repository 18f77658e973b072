"""Round trip measured from the robot's ack, and the link's safety under jitter and loss (fake clock)."""

from __future__ import annotations

import numpy as np
import pytest
from robot_helpers import RIG_DT as DT, LinkRig, check_stream

from cinegen_app.robot.link import LINK_OK


@pytest.mark.parametrize("latency", [0.05, 0.1, 0.15, 0.3, 0.5, 1.0])  # one way: round trips 0.1 to 2 s
def test_latency_reads_the_round_trip(latency):
    rig = LinkRig(latency)
    assert rig.link.status().latency is None  # nothing acknowledged yet: "latency unknown"
    rig.run(3 * latency + 1.0)  # first state after one latency, then round trips
    lat = rig.link.status().latency
    assert lat is not None and lat["samples"] >= 50
    assert lat["median"] == pytest.approx(2 * latency, rel=0.2)
    assert lat["p95"] == pytest.approx(2 * latency, rel=0.2)


def test_latency_under_jitter_median_and_p95():
    rig = LinkRig(0.3, jitter=0.1, loss=0.05)
    rig.run(4.0)
    lat = rig.link.status().latency
    assert lat["median"] == pytest.approx(0.6, rel=0.2)
    assert 0.6 <= lat["p95"] <= 0.6 + 0.1 + 3 * DT  # each way at most latency + jitter / 2


def test_states_without_ack_leave_the_latency_unknown():
    rig = LinkRig(0.1)
    rig.driver.robot.command = lambda st, f=rig.driver.robot.command: (f(st), setattr(rig.driver.robot, "ack", None))
    rig.run(1.0)
    assert rig.link.link == LINK_OK and rig.link.status().latency is None


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_safety_under_jitter_and_loss(seed):
    """--jitter 0.1 --loss 0.05: the stream obeys the limits and never jumps, Stop latches, a
    silent robot is detected within the watchdog time, the link comes back without a jump."""
    rig = LinkRig(0.1, jitter=0.1, loss=0.05, seed=seed)
    rig.run(0.5)
    assert rig.link.link == LINK_OK
    target = np.clip(rig.q0 + np.radians(40.0), rig.limits.lower, rig.limits.upper)
    rig.link.set_target(target)
    assert rig.link.enable()
    rig.run(3.0)
    assert rig.link.link == LINK_OK  # 5 % loss never looks like a lost link
    rig.link.stop()
    rig.run(3.0)
    assert rig.link.stopped and not rig.link.enabled
    p_rest = rig.sent[-1][1]
    rig.run(0.5)
    assert all(np.array_equal(p, p_rest) for _, p, _ in rig.sent[-50:])  # latched
    assert rig.link.enable()
    rig.link.set_target(rig.q0)
    rig.run(1.0)
    # the robot goes silent: lost within the watchdog time of the last state that arrived
    rig.driver.kill()
    last_arrival = None
    while rig.link.link == LINK_OK:
        rig.run(DT)
        m = rig.driver.measured()
        last_arrival = m.received
    t_lost = next(t for t, k in reversed(rig.events) if k == "link lost")
    assert t_lost - last_arrival <= rig.link.timeout + 2 * DT
    assert not rig.link.enabled
    n = len(rig.sent)
    rig.run(0.5)
    assert len(rig.sent) == n  # nothing sent while lost
    rig.driver.restart(rig.q0 - 0.1)
    rig.run(1.0)
    assert rig.link.link == LINK_OK
    first = rig.sent[n][1]
    assert np.all(np.abs(first - (rig.q0 - 0.1)) <= rig.limits.amax * DT * DT + 1e-12)
    assert check_stream(rig.sent[:n], rig.limits) > 500
    check_stream(rig.sent[n:], rig.limits)
