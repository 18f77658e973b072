"""RobotLink state machine on the simulated driver with a fake clock: enable, stop, watchdog, resync, latency."""

from __future__ import annotations

import numpy as np
import pytest
from robot_helpers import RIG_DT as DT, LinkRig, check_stream

from cinegen_app.robot.link import LINK_LOST, LINK_OK

LAT = 0.1


def test_sim_latency_measured_equals_configured():
    for lat in (0.05, 0.1, 0.3):
        rig = LinkRig(latency=lat)
        rig.run(0.5)
        m = rig.driver.measured()
        assert lat - 1e-6 <= m.received - m.stamp <= lat + DT  # state path (the sim ticks at 100 Hz)
        # command path + state path: a step command shows in the measured state 2 x latency later
        rig.link.enable()
        target = rig.q0 + 0.2
        rig.link.set_target(target)
        t_cmd = rig.t + DT  # the next tick sends the first moving command
        while np.allclose(rig.measured(), rig.q0, atol=1e-12, rtol=0):
            rig.run(DT)
        round_trip = rig.t - t_cmd
        assert 2 * lat - 1e-6 <= round_trip <= 2 * lat + 3 * DT


def test_connect_starts_from_measured_and_disabled_holds():
    q0 = np.radians([10, -30, 5, -120, 0, 80, 20])
    rig = LinkRig(initial=q0)
    assert rig.link.initial_q() is None and not rig.link.enable()  # refused before the robot is heard
    rig.run(0.3)
    assert rig.link.link == LINK_OK and "connected" in rig.kinds()
    np.testing.assert_allclose(rig.connected[0], q0)
    np.testing.assert_allclose(rig.link.initial_q(), q0)
    rig.link.set_target(q0 + 0.3)  # the user poses the commanded robot: preview only
    rig.run(1.0)
    np.testing.assert_allclose(rig.measured(), q0, atol=1e-12)
    for _, p, v in rig.sent:
        np.testing.assert_allclose(p, q0, atol=1e-12)
        assert not v.any()


def test_enable_reaches_target_within_limits_and_stop_latches():
    rig = LinkRig()
    rig.run(0.3)
    target = rig.q0 + np.radians([20, -10, 15, 10, -20, 10, 30])
    rig.link.set_target(target)
    assert rig.link.enable()
    rig.run(3.0)
    np.testing.assert_allclose(rig.measured(), target, atol=1e-3)  # 1 mm at 1 m
    assert check_stream(rig.sent, rig.limits) > 300
    # Stop mid-motion: standstill within the acceleration limits, latched, enable off
    rig.link.set_target(rig.q0)
    rig.run(0.3)
    n = len(rig.sent)
    rig.link.stop()
    assert not rig.link.enabled and rig.link.stopped and "stopped" in rig.kinds()
    rig.run(2.0)
    tail = rig.sent[n - 1:]
    check_stream(tail, rig.limits)
    speeds = [np.abs(v).max() for _, _, v in tail]
    assert all(b <= a + 1e-12 for a, b in zip(speeds, speeds[1:]))  # never speeds up
    assert speeds[-1] == 0.0
    assert not np.allclose(rig.measured(), rig.q0, atol=1e-3)  # it did not go on to the target
    rig.link.enable()
    assert not rig.link.stopped
    rig.run(3.0)
    np.testing.assert_allclose(rig.measured(), rig.q0, atol=1e-3)


def test_disable_mid_motion_brakes_then_holds():
    rig = LinkRig()
    rig.run(0.3)
    rig.link.set_target(rig.q0 + 0.5)
    rig.link.enable()
    rig.run(0.5)
    n = len(rig.sent)
    rig.link.disable()
    rig.run(2.0)
    check_stream(rig.sent[n - 1:], rig.limits)  # no jump back to the (lagging) measured q
    _, p, v = rig.sent[-1]
    assert not v.any()
    np.testing.assert_allclose(p, rig.measured(), atol=1e-9)


def test_stop_with_late_commands_holds_where_braking_ends():
    """Stop while commands reach the robot late and in one clump (a scheduler or network hiccup
    near the end of braking): the robot waits at the last command it has, so it stands still for a
    moment before the rest arrives. The link must not take that pause for the robot having settled:
    the command stays where braking ended (no jump back), and the robot ends there too, without
    ever reversing."""
    rig = LinkRig()
    rig.run(0.3)
    rig.link.set_target(rig.q0 + 0.6)
    rig.link.enable()
    rig.run(1.2)  # moving at full speed
    n = len(rig.sent)
    rig.link.stop()
    t_brake = np.abs(rig.link.shaper.velocity / rig.limits.amax).max()  # s
    late_from, late_until = rig.t + t_brake - 0.1, rig.t + t_brake + 0.25  # the last 0.1 s of braking, 0.25 s late
    held = []
    forward = rig.driver.send  # the rig's recorder, then the simulated robot

    def late(stamp, names, position, velocity):  # commands sent inside the window are held back
        if late_from <= rig.t < late_until:
            held.append((stamp, names, position, velocity))
            return
        for h in held:
            forward(*h)
        held.clear()
        forward(stamp, names, position, velocity)

    rig.driver.send = late
    measured = []
    for _ in range(300):
        rig.run(DT)
        measured.append(rig.measured())
    tail = rig.sent[n - 1:]
    check_stream(tail, rig.limits)
    rest = next(i for i, (_, _, v) in enumerate(tail) if not v.any())
    p_rest = tail[rest][1]
    for _, p, _ in tail[rest:]:  # latched: the command stays where braking ended
        assert np.all(np.abs(p - p_rest) <= 1e-12), np.abs(p - p_rest).max()
    np.testing.assert_allclose(rig.measured(), p_rest, atol=1e-12)
    steps = np.diff(np.array(measured), axis=0)  # the robot never moves back (every joint moved up)
    assert np.all(steps >= -1e-12), steps.min()


def test_link_lost_then_back_at_another_pose_resyncs_without_jump():
    rig = LinkRig()
    rig.run(0.3)
    rig.link.set_target(rig.q0 + 0.2)
    rig.link.enable()
    rig.run(0.5)
    rig.driver.kill()  # the robot goes silent
    rig.run(0.45)
    assert rig.link.link == LINK_OK
    rig.run(0.3)
    assert rig.link.link == LINK_LOST and "link lost" in rig.kinds() and not rig.link.enabled
    n = len(rig.sent)
    rig.run(1.0)
    assert len(rig.sent) == n  # nothing streamed while lost
    q_other = rig.q0 - 0.3
    rig.driver.restart(q_other)  # restarted elsewhere
    rig.run(0.5)
    assert rig.link.link == LINK_OK and "link back" in rig.kinds()
    first = rig.sent[n][1]
    assert np.all(np.abs(first - q_other) <= rig.limits.amax * DT * DT + 1e-12)
    check_stream(rig.sent[n:], rig.limits)


def test_tracking_and_limit_events():
    rig = LinkRig()
    rig.run(0.3)
    target = rig.q0.copy()
    target[0] = 10.0  # beyond joint 1's limit: clipped and reported
    rig.link.set_target(target)
    rig.link.enable()
    rig.run(1.0)
    assert "limit" in rig.kinds() and rig.link.status().limit_joints == ["joint1"]
    assert "tracking error" in rig.kinds()  # latency x speed is more than 2 deg
    st = rig.link.status()
    assert st.worst_tracking_error > np.radians(2) and st.driver == "sim" and st.enabled
    assert st.command_rate == pytest.approx(100.0, rel=0.01)


def test_a_new_target_is_commanded_at_once_but_never_faster_than_the_rate_cap():
    """The command thread's wait (`_wait_next`): with a new target and half a period gone since
    the last command, it returns at once, restarting the schedule; with the target arriving
    sooner, not before half a period (the stream's rate cap: twice its rate)."""
    import time

    from cinegen_app.robot.link import EARLY_FRACTION

    rig = LinkRig()
    link = rig.link
    link.period = 0.4  # a slow stream: the bounds below are far apart
    far = time.monotonic() + 3600.0  # the next fixed tick: never reached in this test
    last = time.monotonic() - EARLY_FRACTION * link.period
    link.set_target(rig.q0)
    assert link._wait_next(last, far) < far  # at once, not at the fixed tick
    last = time.monotonic()
    link.set_target(rig.q0)
    resumed = link._wait_next(last, far)
    assert resumed >= last + EARLY_FRACTION * link.period  # the cap holds
    assert resumed < far
