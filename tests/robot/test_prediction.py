"""The predicted robot against the simulated robot's own state (fake clock, 0.3 s one way)."""

from __future__ import annotations

import numpy as np
from robot_helpers import RIG_DT as DT, LinkRig


def test_prediction_leads_the_measured_robot_by_the_latency_and_matches_once_settled():
    lat = 0.3
    rig = LinkRig(lat)
    rig.run(1.5)  # connected, round trips measured
    target = np.clip(rig.q0 + np.radians(25.0), rig.limits.lower, rig.limits.upper)
    rig.link.set_target(target)
    assert rig.link.enable()
    pred, own = [], []
    for _ in range(int(2.0 / DT)):  # a 2 s move: the joints accelerate, cruise, brake
        rig.run(DT)
        pred.append((rig.t, rig.link.predicted()))
        own.append((rig.t, rig.driver.robot.position.copy()))
    own_t = np.array([t for t, _ in own])
    own_q = np.array([q for _, q in own])
    moving, worst = 0, 0.0
    for t, p in pred:
        # the commands already sent reach the robot one latency from now: the prediction is the
        # robot's own state then (where that is inside the run)
        k = int(np.argmin(np.abs(own_t - (t + lat))))
        if abs(own_t[k] - (t + lat)) > DT / 2:
            continue
        err = np.abs(p - own_q[k]).max()
        worst = max(worst, err)
        assert err < np.radians(0.5), (t, np.degrees(err))
        if np.abs(own_q[k] - own_q[max(k - 1, 0)]).max() > 1e-5:
            moving += 1
    assert moving > 50
    print(f"prediction vs the robot one latency later: worst {np.degrees(worst):.4f} deg")
    # the measured ghost is a round trip behind the prediction: at t it shows the state predicted at t - 2 lat
    rig.run(3.0)  # settled
    np.testing.assert_allclose(rig.link.predicted(), rig.driver.measured().position, atol=np.radians(0.05))
    np.testing.assert_allclose(rig.link.predicted(), target, atol=np.radians(0.05))


def test_without_ack_the_prediction_uses_the_round_trip_else_the_last_command():
    rig = LinkRig(0.1)
    rig.run(1.0)
    st = rig.driver.measured()
    st.ack = None
    # no ack: with the round trip, the commands of the last round trip are replayed
    cmds = rig.driver.history.in_flight(st, 0.2)
    assert cmds and all(t > st.received - 0.2 for _, t, _ in cmds)
    assert rig.driver.history.in_flight(st, None) is None
    np.testing.assert_allclose(rig.driver.history.predict(st, rig.limits, None), rig.sent[-1][1])
