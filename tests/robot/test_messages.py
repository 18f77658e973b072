"""JSON and ROS 2 joint-state codecs: round trips, and every malformed case named in the error."""

from __future__ import annotations

import json

import numpy as np
import pytest

from cinegen_app.robot.messages import (JointState, MessageError, decode_json, decode_ros2, encode_json,
                                        encode_ros2, validate)

NAMES = ["joint1", "joint2", "joint3"]
LO, HI = np.array([-1.0, -2.0, 0.0]), np.array([1.0, 2.0, 0.5])


def msg(**over):
    obj = {"seq": 7, "stamp": 1.7e9 + 0.25, "name": NAMES, "position": [0.1, -0.2, 0.3],
           "velocity": [0.0, 1.0, -1.0]}
    obj.update(over)
    return json.dumps(obj)


def test_json_round_trip():
    st = JointState(1.7e9 + 0.123456, NAMES, np.array([0.1, -1e-7, 0.25]), np.array([1.5, 0.0, -2.0]), 42)
    back = decode_json(encode_json(st))
    assert back.seq == 42 and back.stamp == st.stamp and back.name == NAMES
    np.testing.assert_array_equal(back.position, st.position)
    np.testing.assert_array_equal(back.velocity, st.velocity)
    # the wire form is plain JSON with exactly the documented fields
    assert set(json.loads(encode_json(st))) == {"seq", "stamp", "name", "position", "velocity"}


def test_ros2_round_trip_through_a_second_decoder():
    from rosbags.typesys import Stores, get_typestore
    st = JointState(1.7e9 + 0.5, NAMES, np.array([0.1, 0.2, 0.3]), np.array([0.0, 1.0, 2.0]))
    raw = encode_ros2(st)
    other = get_typestore(Stores.ROS2_HUMBLE).deserialize_cdr(raw, "sensor_msgs/msg/JointState")
    assert other.header.stamp.sec == 1_700_000_000 and other.header.stamp.nanosec == 500_000_000
    assert list(other.name) == NAMES
    back = decode_ros2(raw)
    np.testing.assert_array_equal(back.position, st.position)
    assert back.stamp == pytest.approx(st.stamp, abs=1e-9)


@pytest.mark.parametrize("payload, words", [
    (b"{not json", "not JSON"),
    (b"\xff\xfe", "not JSON"),
    ("[1, 2]", "expected a JSON object"),
    (json.dumps({"seq": 1, "stamp": 1.0, "name": [], "position": []}), "missing field 'velocity'"),
    (msg(seq="7"), "'seq' must be an integer"),
    (msg(seq=True), "'seq' must be an integer"),
    (msg(stamp="now"), "'stamp' must be a finite number"),
    (msg(name="joint1"), "'name' must be a list of strings"),
    (msg(name=[1, 2, 3]), "'name' must be a list of strings"),
    (msg(position=[0.1, 0.2]), "'position' has 2 values for 3 names"),
    (msg(velocity=[0.0, 0.0, 0.0, 0.0]), "'velocity' has 4 values for 3 names"),
    (msg(position=[0.1, "x", 0.3]), "position[1] = 'x' is not a finite number"),
    (msg(position=[0.1, None, 0.3]), "position[1] = None"),
    (msg(velocity=[0.0, False, 0.0]), "velocity[1] = False"),
    (msg().replace("0.3]", "NaN]", 1), "position[2] = nan is not a finite number"),
    (msg().replace("-1.0]", "Infinity]", 1), "velocity[2] = inf is not a finite number"),
])
def test_malformed_json_is_named(payload, words):
    with pytest.raises(MessageError) as err:
        decode_json(payload)
    assert words in str(err.value)


@pytest.mark.parametrize("names, position, words", [
    (["joint1", "joint2", "elbow"], [0, 0, 0.1], "unknown joint name(s) ['elbow']"),
    (["joint1", "joint2"], [0, 0], "missing joint(s) ['joint3']"),
    (["joint1", "joint1", "joint3"], [0, 0, 0.1], "repeated joint names"),
    (NAMES, [0, 2.5, 0.1], "joint2 position 2.5 is outside its limits [-2, 2]"),
    (NAMES, [0, 0, -0.2], "joint3 position -0.2 is outside its limits [0, 0.5]"),
])
def test_validate_names_and_limits(names, position, words):
    st = JointState(1.0, names, np.array(position, float), np.zeros(len(names)))
    with pytest.raises(MessageError) as err:
        validate(st, NAMES, LO, HI, 0.01)
    assert words in str(err.value)


def test_validate_reorders_by_name_and_allows_the_tolerance():
    st = JointState(1.0, ["joint3", "joint1", "joint2"], np.array([0.505, 0.1, -0.2]), np.array([3.0, 1.0, 2.0]))
    out = validate(st, NAMES, LO, HI, 0.01)
    np.testing.assert_array_equal(out.position, [0.1, -0.2, 0.505])
    np.testing.assert_array_equal(out.velocity, [1.0, 2.0, 3.0])


def test_garbage_cdr_is_named():
    with pytest.raises(MessageError) as err:
        decode_ros2(b"\x00\x01\x00\x00garbage")
    assert "not a CDR sensor_msgs/msg/JointState" in str(err.value)
